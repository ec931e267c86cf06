"""The training queue: every cell of the paper's grid, in priority order, trained one at a time.

``python -m barrel_lib.train --all`` trains each cell that has no exported checkpoint yet, resuming a
partial run (in the runs folder, or parked in ``data/partial``) where there is one. It is safe to kill
at any moment (a run resumes from its last resume point); a second queue refuses to start while one
runs. ``--status`` prints the queue.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from barrel_lib.checkpoints import read_sidecar
from barrel_lib.training import PrecisionUnavailable, RunLocked, TrainConfig, exclusive, train

# The priority order; a later experiment is one more line (any TrainConfig identity field may be set).
QUEUE: list[dict[str, Any]] = [
    dict(game="MsPacman", arch="bam", adversarial=True),
    dict(game="Breakout", arch="nature", adversarial=False),
    dict(game="MsPacman", arch="nature", adversarial=True),
    dict(game="MsPacman", arch="nature", adversarial=False),
    dict(game="MsPacman", arch="bam", adversarial=False),
    # SpaceInvaders before Breakout: the learning-parity benchmark (2026-12-15) found stock SB3 learning
    # Breakout about twice as fast as our env adapter at the same budget and schedule (it presses FIRE
    # after a life loss; ours does not), so the Breakout cells wait for that fix (README, "Breakout and the
    # RL Zoo"); SpaceInvaders goes on after a life loss without FIRE
    dict(game="SpaceInvaders", arch="bam", adversarial=True),
    dict(game="SpaceInvaders", arch="nature", adversarial=False),
    dict(game="SpaceInvaders", arch="bam", adversarial=False),
    dict(game="SpaceInvaders", arch="nature", adversarial=True),
    dict(game="Breakout", arch="bam", adversarial=True),
    dict(game="Breakout", arch="bam", adversarial=False),
    dict(game="Breakout", arch="nature", adversarial=True),
    # beyond the paper: BAM as its public code computes the gate (issue 12), same budget
    dict(game="MsPacman", arch="bam", adversarial=True, bam_form="product"),
]


def cells(**overrides: Any) -> list[TrainConfig]:
    """The queue's cells as configs, with the same overrides (budget, seed, folders, ...) applied to each."""
    return [TrainConfig(**{**entry, **overrides}) for entry in QUEUE]


def cell_state(cfg: TrainConfig) -> dict[str, Any]:
    """done / partial / not started, with steps and the throughput of the run's last process."""
    if cfg.is_done():
        meta = read_sidecar(cfg.checkpoint)
        training = meta.get("training", {})
        return {"state": "done", "steps": meta["timesteps"], "steps_per_s": training.get("last_steps_per_s"),
                "cpu": training.get("last_cpu"), "precision": meta.get("precision", "float32"),
                "evaluation": meta["evaluation"]["mean"]}
    point = cfg.resume_point()
    if point is None:
        return {"state": "not started", "steps": 0}
    last = (point.get("segments") or [None])[-1]
    rate = round((last["end_step"] - last["start_step"]) / last["seconds"], 1) if last and last["seconds"] else None
    return {"state": "partial", "steps": point["num_timesteps"], "steps_per_s": rate,
            "cpu": last["cpu"] if last else None, "precision": point.get("precision", "float32"),
            "where": point["where"]}


def status(**overrides: Any) -> str:
    """The queue as a table: one line per cell, in order."""
    lines = [f"{'cell':<28} {'state':<12} {'steps':>21}  {'last run':<28} precision"]
    for cfg in cells(**overrides):
        s = cell_state(cfg)
        steps = f"{s['steps']:,} of {cfg.timesteps:,}" if s["state"] == "partial" else f"{s['steps']:,}"
        rate = f"{s['steps_per_s']} steps/s ({(s.get('cpu') or '?')[:12]})" if s.get("steps_per_s") else "-"
        extra = f"  eval {s['evaluation']:.1f}" if s["state"] == "done" else ""
        lines.append(f"{cfg.game + ' ' + cfg.name:<28} {s['state']:<12} {steps:>21}  {rate:<28} "
                     f"{s.get('precision', '-')}{extra}")
    return "\n".join(lines)


def train_cell(cfg: TrainConfig, who: str = "queue") -> str:
    """Bring one cell to done: nothing if it is done, else train it (resuming its run) and export it.
    Returns ``done already``, ``exported`` or ``skipped: <why>``. The local queue and the Ray grid both call it."""
    label = f"{cfg.game} {cfg.name}"
    if cfg.is_done():
        return "done already"
    print(f"{who}: training {label} ({cfg.command()})", flush=True)
    try:
        train(cfg, resume=True)
    except (PrecisionUnavailable, RunLocked) as err:
        print(f"{who}: skipping {label}: {err}", flush=True)
        return f"skipped: {err}"
    print(f"{who}: exported {label} to {cfg.checkpoint}", flush=True)
    return "exported"


def run_queue(**overrides: Any) -> list[str]:
    """Train every unfinished cell in order; returns what it did per cell. One queue at a time."""
    probe = TrainConfig(**{**QUEUE[0], **overrides})
    done: list[str] = []
    with exclusive(probe.runs_dir / ".queue.lock", "the training queue"):
        for cfg in cells(**overrides):
            outcome = train_cell(cfg)
            if outcome == "done already":
                continue
            done.append(f"{outcome.split(':')[0]} {cfg.game} {cfg.name}")
            if outcome == "exported":
                write_models_readme(**overrides)
    return done


def models_readme(**overrides: Any) -> str:
    """``data/models/README.md``: the twelve cells with steps, precision, evaluations, throughput, wall time,
    the RL Zoo at the same budget and the command, all read from the sidecars and run folders."""
    from barrel_lib.reference import zoo_at

    lines = ["# Shipped agents", "", "Generated by `python -m barrel_lib.queue` from the sidecars (`<regime>.json`) "
             "and the run folders; the queue rewrites it after every export. Evaluations: 10 whole games, seed 1000, "
             "envpool, float32. Zoo: the RL Zoo's PPO evaluations between 1.9M and 2.1M steps (sampled actions; "
             "`data/reference/rl-zoo-ppo/`), a snapshot of its 10M-step run whose schedules anneal over 10M.", "",
             "| game | regime | state | steps | precision | eval sampled | eval argmax | zoo at 2M | ours / zoo "
             "| steps/s (last run, CPU) | wall time | command |", "|" + " --- |" * 12]
    for cfg in cells(**overrides):
        s = cell_state(cfg)
        zoo = zoo_at(cfg.game)
        row = [cfg.game, cfg.name, s["state"], f"{s['steps']:,}", s.get("precision", "")]
        if s["state"] == "done":
            meta = read_sidecar(cfg.checkpoint)
            ev, am = meta["evaluation"], meta.get("evaluation_argmax")
            wall = meta.get("training", {}).get("wall_seconds")
            row += [f"{ev['mean']:.1f} +- {ev['std']:.1f}", f"{am['mean']:.1f} +- {am['std']:.1f}" if am else "",
                    f"{zoo:.0f}", f"{ev['mean'] / zoo:.2f}"]
            rate = f"{s['steps_per_s']} ({s.get('cpu')})" if s.get("steps_per_s") else "not recorded"
            row += [rate, f"{wall / 3600:.1f} h" if wall else "not recorded"]
        else:
            rate = f"{s['steps_per_s']} ({s.get('cpu')})" if s.get("steps_per_s") else ""
            row += ["", "", f"{zoo:.0f}", "", rate, ""]
        row.append(f"`{cfg.command()}`")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def write_models_readme(**overrides: Any) -> Path:
    """Rewrite ``data/models/README.md`` (for the default folders) from the current state."""
    from barrel_lib.results import write_atomic

    probe = TrainConfig(**{**QUEUE[0], **overrides})
    return write_atomic(probe.models_dir / "README.md", models_readme(**overrides))


if __name__ == "__main__":
    print(write_models_readme())
