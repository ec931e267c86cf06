"""The training queue: every cell of the paper's grid, in priority order, trained one at a time.

``python -m barrel_lib.train --all`` trains each cell that has no exported checkpoint yet, resuming a
partial run (in the runs folder, or parked in ``data/partial``) where there is one. It is safe to kill
at any moment (a run resumes from its last resume point); a second queue refuses to start while one
runs. ``--status`` prints the queue.
"""

from __future__ import annotations

import json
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
    dict(game="Breakout", arch="bam", adversarial=True),
    dict(game="SpaceInvaders", arch="bam", adversarial=True),
    dict(game="Breakout", arch="bam", adversarial=False),
    dict(game="Breakout", arch="nature", adversarial=True),
    dict(game="SpaceInvaders", arch="nature", adversarial=False),
    dict(game="SpaceInvaders", arch="bam", adversarial=False),
    dict(game="SpaceInvaders", arch="nature", adversarial=True),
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


def run_queue(**overrides: Any) -> list[str]:
    """Train every unfinished cell in order; returns what it did per cell. One queue at a time."""
    probe = TrainConfig(**{**QUEUE[0], **overrides})
    done: list[str] = []
    with exclusive(probe.runs_dir / ".queue.lock", "the training queue"):
        for cfg in cells(**overrides):
            label = f"{cfg.game} {cfg.name}"
            if cfg.is_done():
                continue
            print(f"queue: training {label} ({cfg.command()})", flush=True)
            try:
                train(cfg, resume=True)
            except (PrecisionUnavailable, RunLocked) as err:
                print(f"queue: skipping {label}: {err}", flush=True)
                done.append(f"skipped {label}")
                continue
            done.append(f"exported {label}")
            print(f"queue: exported {label} to {cfg.checkpoint}", flush=True)
    return done


def parked_steps(cfg: TrainConfig) -> int:
    """Steps of the parked copy of a cell (0 if none)."""
    marker = cfg.parked / "latest.json"
    return json.loads(marker.read_text())["num_timesteps"] if marker.exists() else 0
