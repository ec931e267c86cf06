"""The training queue: every cell of the paper's grid, in priority order (``machine_order``: a bf16 run waits
for a bf16 CPU while other cells are left), trained one at a time.

``python -m barrel_lib.train --all`` trains each cell that has no exported checkpoint yet, resuming a
partial run (in the runs folder, or parked in ``data/partial``) where there is one. It is safe to kill
at any moment (a run resumes from its last resume point); a second queue refuses to start while one
runs. ``--status`` prints the queue.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from barrel_lib.training.checkpoints import REPO_ROOT, read_sidecar
from barrel_lib.core.precision import cpu_has_bf16
from barrel_lib.core.registry import TRAINING
from barrel_lib.training.resume import PrecisionUnavailable, ResumeFormatError
from barrel_lib.training.locks import RunLocked, exclusive
from barrel_lib.training.config import TrainConfig, sidecar_mismatches
from barrel_lib.training.run import train

QUEUE = TRAINING  # the registry's cells in priority order (tests give the queue a list of their own here)


class Outcome(enum.Enum):
    """What bringing one cell to done did."""

    DONE_ALREADY = "done already"
    EXPORTED = "exported"
    SKIPPED = "skipped"


@dataclass(frozen=True)
class CellOutcome:
    """``train_cell``'s answer: what it did and, for a skipped cell, why (it prints as ``skipped: <why>``)."""

    outcome: Outcome
    why: str = ""

    def __str__(self) -> str:
        return f"{self.outcome.value}: {self.why}" if self.why else self.outcome.value


def cells(**overrides: Any) -> list[TrainConfig]:
    """The queue's cells as configs, with the same overrides (budget, seed, folders, ...) applied to each."""
    return [TrainConfig(**{**entry, **overrides}) for entry in QUEUE]


# what names a cell of the paper's grid in ``QUEUE``, at any budget and seed, snapshots kept or not
PAPER_FIELDS = ("game", "arch", "adversarial", "seed", "timesteps", "snapshots")


def beyond_the_paper(cfg: TrainConfig) -> bool:
    """A cell of one of ``QUEUE``'s experiment lines (a line setting a field beyond ``PAPER_FIELDS``)."""
    return any(set(entry) - set(PAPER_FIELDS) and all(getattr(cfg, k) == v for k, v in entry.items()) for entry in QUEUE)


def waits_for_bf16(cfg: TrainConfig, bf16_here: bool | None = None) -> bool:
    """A partial run computing in bfloat16, under ``auto``, on a CPU without bf16 instructions (``bf16_here``:
    this one's flags unless given). Here it could only go on in float32, and would stay float32 after (a
    resumed run keeps its precision); on a bf16 CPU its rest runs 2.7x faster (adversarial regime; most hours saved,
    docs/lab-notes.md, "Which cell a machine trains"), so here the queue trains the other cells of the paper's grid first."""
    if cfg.precision != "auto" or cfg.device == "cuda" or (cpu_has_bf16() if bf16_here is None else bf16_here):
        return False
    point = None if cfg.is_done() else cfg.resume_point()
    return point is not None and point.get("precision") == "bfloat16"


def machine_order(cfgs: list[TrainConfig], bf16_here: bool | None = None) -> list[TrainConfig]:
    """The order this machine trains the cells in: the queue's, with ``waits_for_bf16`` cells moved behind the
    other cells of the paper's grid (they are still trained here, in float32, once those are done), and the
    experiments beyond the paper behind every cell of it: the paper's twelve agents come first."""
    return sorted(cfgs, key=lambda cfg: (beyond_the_paper(cfg), waits_for_bf16(cfg, bf16_here)))  # stable otherwise


class State(enum.Enum):
    """Where a cell of the queue stands on this machine."""

    DONE = "done"
    CORRUPTED = "corrupted"
    PARTIAL = "partial"
    NOT_STARTED = "not started"


@dataclass(frozen=True)
class CellState:
    """A cell's state with its steps; the throughput, CPU and precision of the run's last process where it has
    trained; the sampled evaluation of a done cell; the damage of a corrupted one; and, for a cell whose path holds
    an agent trained otherwise, how that agent differs from the cell (``replaces``)."""

    state: State
    steps: int = 0
    steps_per_s: float | None = None
    cpu: str | None = None
    precision: str | None = None
    evaluation: float | None = None
    why: str = ""
    replaces: tuple[str, ...] = ()

    @property
    def done(self) -> bool:
        return self.state is State.DONE


def cell_state(cfg: TrainConfig) -> CellState:
    """done / corrupted / partial / not started, with steps and the throughput of the run's last process."""
    damage = cfg.damage()
    if damage:
        return CellState(State.CORRUPTED, why=damage)
    if cfg.is_done():
        meta = read_sidecar(cfg.checkpoint)
        training = meta.get("training", {})
        return CellState(State.DONE, meta["timesteps"], training.get("last_steps_per_s"), training.get("last_cpu"),
                         precision_label(training.get("segments"), meta.get("precision", "float32")),
                         meta["evaluation"]["mean"])
    # a checkpoint at the cell's path that is not done was trained otherwise (the Breakout agent trained
    # before the FIRE adapter): it stays shipped, and the book uses it, until the cell's own run replaces it
    replaces = tuple(sidecar_mismatches(cfg, read_sidecar(cfg.checkpoint))) if cfg.checkpoint.exists() else ()
    point = cfg.resume_point()
    if point is None:
        return CellState(State.NOT_STARTED, replaces=replaces)
    return CellState(State.PARTIAL, point["num_timesteps"], **last_run(point), replaces=replaces)


def last_run(point: dict[str, Any]) -> dict[str, Any]:
    """A resume point's precision, and the throughput and CPU of the last process that trained it."""
    last = (point.get("segments") or [None])[-1]
    rate = round((last["end_step"] - last["start_step"]) / last["seconds"], 1) if last and last["seconds"] else None
    return {"steps_per_s": rate, "cpu": last["cpu"] if last else None,
            "precision": precision_label(point.get("segments"), point.get("precision", "float32"))}


def precision_label(segments: list[dict[str, Any]] | None, precision: str) -> str:
    """A run's precision, or, where it switched (a bf16 run resumed on a CPU without bf16), each precision from
    the step it began at: ``bfloat16, float32 from 220,000``."""
    changes = []
    for seg in segments or []:
        if not changes or seg["precision"] != changes[-1][0]:
            changes.append((seg["precision"], seg["start_step"]))
    if len(changes) < 2:
        return precision
    return ", ".join([changes[0][0]] + [f"{p} from {step:,}" for p, step in changes[1:]])


def hours_left(cfg: TrainConfig, s: CellState, shipped: list[TrainConfig]) -> str:
    """The cell's estimated hours left at its last measured rate (a cell not started: at its regime's last rate
    in the same game, ``~``); empty when done or never measured. The rate is the CPU's that measured it."""
    if s.state in (State.DONE, State.CORRUPTED):
        return ""
    rate, approx = s.steps_per_s, ""
    if not rate:
        twins = [t for t in shipped if t.game == cfg.game and t.regime == cfg.regime and t.is_done()]
        rate = next((r for r in (read_sidecar(t.checkpoint).get("training", {}).get("last_steps_per_s") for t in twins) if r), None)
        approx = "~"
    if not rate:
        return ""
    return f"  {approx}{(cfg.timesteps - s.steps) / rate / 3600:.1f} h left"


def status(**overrides: Any) -> str:
    """The queue as a table: one line per cell, in order, with each unfinished cell's estimated hours left."""
    lines = [f"{'cell':<32} {'state':<12} {'steps':>22}  {'last run':<28} precision"]
    queue = cells(**overrides)
    for cfg in queue:
        s = cell_state(cfg)
        steps = f"{s.steps:,} of {cfg.timesteps:,}" if s.state is State.PARTIAL else f"{s.steps:,}"
        rate = f"{s.steps_per_s} steps/s ({(s.cpu or '?')[:12]})" if s.steps_per_s else "-"
        extra = f"  eval {s.evaluation:.1f}" if s.done else \
            f"  {s.why}" if s.state is State.CORRUPTED else hours_left(cfg, s, queue)
        if s.replaces:
            extra += f"  (replaces the shipped agent: {'; '.join(s.replaces)})"
        if waits_for_bf16(cfg):
            extra += "  (trained last on this CPU, which has no bf16: it goes on faster on one that has)"
        lines.append(f"{cfg.game + ' ' + cfg.name:<32} {s.state.value:<12} {steps:>22}  {rate:<28} "
                     f"{s.precision or '-'}{extra}")
    return "\n".join(lines)


def interim_agents(**overrides: Any) -> list[str]:
    """One line per agent shipped at a cell's path but trained otherwise (the queue trains that cell again):
    the pages use it meanwhile, in the cell's own env protocol."""
    out = []
    for cfg in cells(**overrides):
        replaces = cell_state(cfg).replaces
        if replaces:
            out.append(f"{cfg.game} `{cfg.name}` is shipped until its cell is trained again: it differs from the cell in "
                       f"{'; '.join(replaces)}. The pages use it meanwhile, playing in the cell's env (`{cfg.command()}` "
                       "retrains it; the queue has it).")
    return out


def train_cell(cfg: TrainConfig, who: str = "queue") -> CellOutcome:
    """Bring one cell to done: nothing if it is done, else train it (resuming its run) and export it.
    The local queue and the Ray grid both call it."""
    label = f"{cfg.game} {cfg.name}"
    if cfg.is_done():
        return CellOutcome(Outcome.DONE_ALREADY)
    damage = cfg.damage()
    if damage:  # restoring it from git is seconds; training it again is hours: the queue leaves that to a person
        print(f"{who}: skipping {label}: {damage} (or delete both files to train it again)", flush=True)
        return CellOutcome(Outcome.SKIPPED, damage)
    print(f"{who}: training {label} ({cfg.command()})", flush=True)
    try:
        train(cfg, resume=True)
    except (PrecisionUnavailable, RunLocked, ResumeFormatError) as err:
        print(f"{who}: skipping {label}: {err}", flush=True)
        return CellOutcome(Outcome.SKIPPED, str(err))
    print(f"{who}: exported {label} to {cfg.checkpoint}; the pages that use it: python -m barrel_lib.book --stale", flush=True)
    return CellOutcome(Outcome.EXPORTED)


def run_queue(**overrides: Any) -> list[str]:
    """Train every unfinished cell in order; returns what it did per cell. One queue at a time."""
    probe = TrainConfig(**{**QUEUE[0], **overrides})
    done: list[str] = []
    with exclusive(probe.runs_dir / ".queue.lock", "the training queue"):
        for cfg in machine_order(cells(**overrides)):
            result = train_cell(cfg)
            if result.outcome is Outcome.DONE_ALREADY:
                continue
            done.append(f"{result.outcome.value} {cfg.game} {cfg.name}")
            if result.outcome is Outcome.EXPORTED:
                write_models_readme(**overrides)
    return done


def shipped_snapshots(cfg: TrainConfig) -> list[tuple[int, dict[str, Any]]]:
    """The snapshot agents a cell's run has exported so far (``--snapshots``), as ``(step, sidecar)`` in step order."""
    return [(step, read_sidecar(cfg.snapshot_checkpoint(step))) for step in cfg.snapshots
            if cfg.snapshot_checkpoint(step).exists() and cfg.snapshot_checkpoint(step).with_suffix(".json").exists()]


def snapshot_state(cfg: TrainConfig, step: int) -> str:
    """A snapshot row's state in the tables: which run it is the state of."""
    return f"snapshot of `{cfg.name}` at {step:,}"


ZOO_WINDOW = 100_000  # the zoo's evaluations within this many steps of an agent's are its "zoo at the same steps"


def models_readme(**overrides: Any) -> str:
    """``data/models/README.md``: every cell of the queue, and below a run the snapshots it has exported, with steps,
    precision, evaluations, throughput, wall time, the RL Zoo near the same steps and the command, all read from
    the sidecars and run folders."""
    from barrel_lib.training.reference import zoo_at

    lines = ["# Shipped agents", "", "Generated by `python -m barrel_lib.training.queue` from the sidecars (`<regime>.json`) "
             "and the run folders; the queue rewrites it after every export. Evaluations: 10 whole games, seed 1000, "
             "envpool, float32. Zoo: the RL Zoo's PPO evaluations within 0.1M steps of the cell's budget (of a snapshot's "
             "step; sampled actions; `data/reference/rl-zoo-ppo/`), from its 10M-step run whose "
             "schedules anneal over 10M. A run that keeps snapshots lists each one it has exported below its own row.", "",
             "| game | regime | state | steps | precision | eval sampled | eval argmax | zoo at the same steps | ours / zoo "
             "| steps/s (last run, CPU) | wall time | command |", "|" + " --- |" * 12]
    near = lambda game, steps: zoo_at(game, steps - ZOO_WINDOW, steps + ZOO_WINDOW)  # noqa: E731
    for cfg in cells(**overrides):
        s = cell_state(cfg)
        zoo = near(cfg.game, cfg.timesteps)
        if s.replaces:  # the agent shipped at the cell's path meanwhile, trained otherwise
            meta = read_sidecar(cfg.checkpoint)
            row = [cfg.game, cfg.name, f"shipped until retrained ({'; '.join(s.replaces)})", f"{meta['timesteps']:,}",
                   meta.get("precision", "float32"), *agent_columns(meta, zoo, meta.get("training", {}))]
            command = f"`{meta['command']}`" if meta.get("command") else "not recorded (handed over)"
            lines.append("| " + " | ".join(row + [command]) + " |")
        state, steps, s = committed_state(cfg, s)
        row = [cfg.game, cfg.name, state, f"{steps:,}", s.precision or ""]
        if s.done:
            meta = read_sidecar(cfg.checkpoint)
            row += agent_columns(meta, zoo, {"last_steps_per_s": s.steps_per_s, "last_cpu": s.cpu,
                                             **meta.get("training", {})})
        else:
            rate = f"{s.steps_per_s} ({s.cpu})" if s.steps_per_s else ""
            row += ["", "", f"{zoo:.0f}", "", rate, ""]
        row.append(f"`{cfg.command()}`")
        lines.append("| " + " | ".join(row) + " |")
        for step, meta in shipped_snapshots(cfg):
            row = [cfg.game, cfg.snapshot_checkpoint(step).stem, snapshot_state(cfg, step), f"{meta['timesteps']:,}",
                   meta.get("precision", "float32"), *agent_columns(meta, near(cfg.game, step), meta.get("training", {}))]
            lines.append("| " + " | ".join(row + [f"`{cfg.command()}`"]) + " |")
    return "\n".join(lines) + "\n"


def committed_state(cfg: TrainConfig, s: CellState) -> tuple[str, int, CellState]:
    """A cell's state as the committed tables give it (``cell_state`` is this machine's): a partial cell
    at its park, what a fresh clone resumes from, or marked as a runs folder outside git. Returns the
    state's text, its steps and ``s`` with the park's precision and last throughput."""
    parked = cfg.resume_point(parked_only=True) if not s.done else None
    if parked is not None:
        where = cfg.parked.relative_to(REPO_ROOT) if cfg.parked.is_relative_to(REPO_ROOT) else cfg.parked
        return f"partial, parked (`{where}`)", parked["num_timesteps"], replace(s, **last_run(parked))
    if s.state is State.PARTIAL:
        return "partial, not parked (a runs folder outside git)", s.steps, s
    return s.state.value, s.steps, s


def agent_columns(meta: dict[str, Any], zoo: float, training: dict[str, Any]) -> list[str]:
    """A shipped agent's columns of the models table: evaluations, the zoo, throughput and wall time."""
    ev, am = meta["evaluation"], meta.get("evaluation_argmax")
    wall, rate = training.get("wall_seconds"), training.get("last_steps_per_s")
    return [f"{ev['mean']:.1f} +- {ev['std']:.1f}", f"{am['mean']:.1f} +- {am['std']:.1f}" if am else "",
            f"{zoo:.0f}", f"{ev['mean'] / zoo:.2f}", f"{rate} ({training.get('last_cpu')})" if rate else "not recorded",
            f"{wall / 3600:.1f} h" if wall else "not recorded"]


def write_models_readme(**overrides: Any) -> Path:
    """Rewrite ``data/models/README.md`` (for the default folders) from the current state."""
    from barrel_lib.core.paths import write_atomic

    probe = TrainConfig(**{**QUEUE[0], **overrides})
    return write_atomic(probe.models_dir / "README.md", models_readme(**overrides))


if __name__ == "__main__":
    print(write_models_readme())
