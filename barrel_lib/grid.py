"""The experiment grid on Ray: the registry's training cells (or a grid of your own in ``grid.toml``) and their
evaluation cells.

    python -m barrel_lib.grid train                  # every unfinished cell of the queue, on this machine's cores
    python -m barrel_lib.grid evaluate               # the book's cells for every finished checkpoint
    python -m barrel_lib.grid train --profile zoo    # the RL Zoo budget: 10M steps, seeds 0-2
    python -m barrel_lib.grid train --address auto   # on a running Ray cluster (see the README)

A training cell is the local queue's: the same ``TrainConfig``, the same is-it-done check and the same
``queue.train_cell`` (resume, export); nothing about training is written here. Tasks are idempotent: a
finished cell is skipped, and a task whose worker dies is retried by Ray (``max_retries``) and resumes from
the cell's last resume point. An evaluation cell is one cached result of ``tables`` (a Table 2 score, a
Table 3 state cell), keyed by the checkpoint's sha256, so it lands in ``data/results/cells/`` exactly as a
notebook would compute it, and the notebooks then find it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from barrel_lib.training.checkpoints import REGIMES, REPO_ROOT
from barrel_lib.method.envs import GAMES, check_game
from barrel_lib.training.config import TrainConfig
from barrel_lib.training.queue import CellOutcome, Outcome, train_cell

GRID_FILE = REPO_ROOT / "grid.toml"


@dataclass
class Grid:
    """The grid as ``grid.toml`` declares it (``[train]``, ``[evaluate]``, and ``[profiles.<name>]`` overrides).

    Training cells: the registry's (``registry.TRAINING``, the local queue's cells in its order) unless the
    file names ``games``, ``regimes``, ``seeds`` or ``timesteps``, which make the grid their product instead
    (the paper's games and regimes, seed 0 and 2M steps for the ones it leaves out). Evaluation settings left
    out are the book's (``tables.Budget``, ``tables.ACTIONS``, the paper's epsilons)."""

    games: list[str] | None = None
    regimes: list[str] | None = None
    seeds: list[int] | None = None
    timesteps: int | None = None
    options: dict[str, Any] = field(default_factory=dict)  # any other TrainConfig field, for every cell
    cpus_per_task: int = 2
    gpus_per_task: float = 0
    max_retries: int = 3
    # evaluation: the book's cells per finished checkpoint (None: the book's own setting)
    episodes: int | None = None
    actions: list[str] | None = None
    table2_eps: float | None = None
    defense_eps: list[float] | None = None
    max_states: int | None = None
    max_steps: int | None = None  # clean games' cap (agent steps)
    attacked_max_steps: int | None = None  # attacked games' cap
    results_dir: str = ""  # where the cells go; empty: data/results (where the notebooks look)

    def __post_init__(self) -> None:
        for g in self.games or ():
            check_game(g)
        for r in self.regimes or ():
            if r not in REGIMES:
                raise ValueError(f"grid: unknown regime {r!r}; valid: {', '.join(REGIMES)}")
        if self.cpus_per_task < 1 or self.max_retries < 0:
            raise ValueError("grid: cpus_per_task must be at least 1 and max_retries at least 0")
        known = {f.name for f in fields(TrainConfig)} - {"game", "arch", "adversarial", "seed", "timesteps"}
        unknown = set(self.options) - known
        if unknown:
            raise ValueError(f"grid: unknown training options {sorted(unknown)}; valid: {', '.join(sorted(known))}")

    @property
    def product(self) -> bool:
        """Whether the file declares its own grid (a product) rather than training the registry's cells."""
        return any(v is not None for v in (self.games, self.regimes, self.seeds, self.timesteps))

    def budget(self):
        """The book's ``tables.Budget`` for this grid's evaluation cells (its results folder, caps, counts)."""
        from barrel_lib.analysis.tables import Budget

        given = {k: getattr(self, k) for k in ("episodes", "max_states", "max_steps", "attacked_max_steps")
                 if getattr(self, k) is not None}
        return Budget(**given, results_dir=self.results_dir or None)

    def evaluation(self) -> tuple[list[str], float, list[float]]:
        """Actions, Table 2's epsilon and Table 3's epsilons of the evaluation cells (the book's where not given)."""
        from barrel_lib.core import paper
        from barrel_lib.analysis.tables import ACTIONS

        return (list(self.actions or ACTIONS), self.table2_eps if self.table2_eps is not None else paper.TABLE2_EPSILON,
                list(self.defense_eps or paper.EPSILONS))

    def train_cells(self) -> list[TrainConfig]:
        """The registry's cells with the file's options, or the file's product of (game, regime, seed); ``TrainConfig``
        validates each."""
        if not self.product:
            from barrel_lib.training.queue import cells

            return cells(**self.options)
        games, regimes = self.games or list(GAMES), self.regimes or list(REGIMES)
        return [TrainConfig(game=g, arch=REGIMES[r][0], adversarial=REGIMES[r][1], seed=s,
                            timesteps=self.timesteps or 2_000_000, **self.options)
                for g in games for r in regimes for s in self.seeds or [0]]


def load_grid(path: Path = GRID_FILE, profile: str | None = None) -> Grid:
    """Read ``grid.toml``; a profile's keys replace the ``[train]``/``[evaluate]`` ones."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"grid: no config file {path}; copy the repository's grid.toml and edit it")
    raw = tomllib.loads(path.read_text())
    values = {**raw.get("train", {}), **raw.get("evaluate", {})}
    if profile is not None:
        profiles = raw.get("profiles", {})
        if profile not in profiles:
            raise ValueError(f"grid: unknown profile {profile!r}; {path} defines: {', '.join(profiles) or 'none'}")
        values.update(profiles[profile])
    options = values.setdefault("options", {})
    for key, value in options.items():  # folders relative to the grid file, wherever the workers start
        if key.endswith("_dir") and not Path(value).is_absolute():
            options[key] = str((path.parent / value).resolve())
    if values.get("results_dir") and not Path(values["results_dir"]).is_absolute():
        values["results_dir"] = str((path.parent / values["results_dir"]).resolve())
    allowed = {f.name for f in fields(Grid)}
    unknown = set(values) - allowed
    if unknown:
        raise ValueError(f"grid: unknown keys {sorted(unknown)} in {path}; valid: {', '.join(sorted(allowed))}")
    return Grid(**values)


# ---------------------------------------------------------------- tasks (run inside Ray workers)
def _train_task(cfg_fields: dict[str, Any], threads: int) -> CellOutcome:
    """One training cell in a Ray worker: the queue's ``train_cell``. Leaves the worker's pid in the run folder."""
    import torch

    torch.set_num_threads(threads)
    cfg = TrainConfig(**cfg_fields)
    cfg.run_dir.mkdir(parents=True, exist_ok=True)
    (cfg.run_dir / "grid-worker.pid").write_text(str(os.getpid()))
    return train_cell(cfg, who="grid")


def evaluation_cells(grid: Grid, cfg: TrainConfig) -> list[tuple[str, dict[str, Any]]]:
    """The book's cached cells of one finished checkpoint: Table 2's scores (default and attacked env, every
    action mode), Table 1's recovered scores and Table 3's states (BAM-CNN-Adv.)."""
    from barrel_lib.method.decide import Setting

    actions, table2_eps, defense_eps = grid.evaluation()
    out = []
    for act in actions:
        out.append(("reward", dict(setting=Setting(), actions=act)))
        out.append(("reward", dict(setting=Setting(table2_eps), actions=act)))
        if cfg.regime == "bam_adv":
            out.append(("reward", dict(setting=Setting(table2_eps, "mask"), actions=act)))
    if cfg.regime == "bam_adv":
        out += [("defense", dict(setting=Setting(e, "mask"))) for e in defense_eps]
    return out


def _evaluate_task(kind: str, game: str, regime: str, spec: dict[str, Any], grid_fields: dict[str, Any],
                   threads: int) -> str:
    """One cached evaluation cell in a Ray worker (computed only if ``data/results/cells`` lacks it)."""
    import torch

    from barrel_lib.analysis.tables import reward_cell, state_cell

    torch.set_num_threads(threads)
    budget = Grid(**grid_fields).budget()
    if kind == "reward":
        reward_cell(game, regime, spec["setting"], spec["actions"], budget)
    else:
        state_cell(game, regime, spec["setting"], budget)
    return f"{kind} {game} {regime} {spec['setting'].slug}"


# ---------------------------------------------------------------- drivers
def _init_ray(address: str | None, num_cpus: int | None):
    import ray

    if address:
        ray.init(address=address, include_dashboard=False, log_to_driver=True)
    else:  # local: this machine's cores, no dashboard (it would compete with training for them)
        ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, log_to_driver=True)
    return ray


def run_train(grid: Grid, address: str | None = None, num_cpus: int | None = None) -> dict[str, CellOutcome]:
    """Train every unfinished cell of the grid as Ray tasks; returns ``Game/name -> outcome``."""
    todo = [c for c in grid.train_cells() if not c.is_done()]
    outcomes = {f"{c.game}/{c.name}": CellOutcome(Outcome.DONE_ALREADY) for c in grid.train_cells() if c.is_done()}
    if not todo:
        return outcomes
    ray = _init_ray(address, num_cpus)
    try:
        task = ray.remote(num_cpus=grid.cpus_per_task, num_gpus=grid.gpus_per_task, max_retries=grid.max_retries)(_train_task)
        refs = {f"{c.game}/{c.name}": task.remote(asdict(c), grid.cpus_per_task) for c in todo}
        for name, ref in refs.items():
            outcomes[name] = ray.get(ref)
            print(f"grid: {name}: {outcomes[name]}", flush=True)
    finally:
        ray.shutdown()
    return outcomes


def run_evaluate(grid: Grid, address: str | None = None, num_cpus: int | None = None) -> list[str]:
    """Compute the evaluation cells of every finished checkpoint of the grid as Ray tasks."""
    from barrel_lib.training.checkpoints import MODELS_DIR

    if Path(grid.options.get("models_dir", MODELS_DIR)).resolve() != MODELS_DIR.resolve():
        raise ValueError(f"grid evaluate reads the shipped checkpoints in {MODELS_DIR} (the book's); this grid trains "
                         "into another models_dir: copy its checkpoints there, or drop models_dir from [train.options]")
    jobs = [(kind, c.game, c.name, spec) for c in grid.train_cells() if c.is_done()
            for kind, spec in evaluation_cells(grid, c)]
    if not jobs:
        return []
    ray = _init_ray(address, num_cpus)
    try:
        task = ray.remote(num_cpus=grid.cpus_per_task, num_gpus=grid.gpus_per_task, max_retries=grid.max_retries)(_evaluate_task)
        refs = [task.remote(kind, g, r, spec, asdict(grid), grid.cpus_per_task) for kind, g, r, spec in jobs]
        done = [ray.get(ref) for ref in refs]
    finally:
        ray.shutdown()
    for d in done:
        print(f"grid: {d}", flush=True)
    return done


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m barrel_lib.grid", description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("train", "evaluate"))
    ap.add_argument("--config", type=Path, default=GRID_FILE, help="the grid file (default: grid.toml)")
    ap.add_argument("--profile", default=None, help="a [profiles.<name>] of the grid file, e.g. zoo")
    ap.add_argument("--address", default=None, help="a running Ray cluster (auto, or host:port); default: local")
    ap.add_argument("--num-cpus", type=int, default=None, help="local Ray only: cores to use (default: all)")
    a = ap.parse_args(argv)
    try:
        grid = load_grid(a.config, a.profile)
        if a.what == "evaluate":
            from barrel_lib.training.checkpoints import MODELS_DIR

            if Path(grid.options.get("models_dir", MODELS_DIR)).resolve() != MODELS_DIR.resolve():
                raise ValueError("grid evaluate reads the shipped checkpoints in data/models; drop models_dir from "
                                 "[train.options] or copy the grid's checkpoints there")
    except (FileNotFoundError, ValueError) as err:
        sys.exit(str(err))
    if a.what == "train":
        outcomes = run_train(grid, a.address, a.num_cpus)
        count = lambda o: sum(v.outcome is o for v in outcomes.values())
        bad = {k: v for k, v in outcomes.items() if v.outcome is Outcome.SKIPPED}
        print(f"grid: {len(outcomes)} cells, {count(Outcome.EXPORTED)} exported, "
              f"{count(Outcome.DONE_ALREADY)} done already, {len(bad)} skipped", flush=True)
        if bad:
            sys.exit("grid: skipped cells:\n" + "\n".join(f"{k}: {v}" for k, v in bad.items()))
    else:
        print(f"grid: {len(run_evaluate(grid, a.address, a.num_cpus))} evaluation cells present", flush=True)


if __name__ == "__main__":
    main()
