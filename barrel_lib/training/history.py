"""What a run records of itself: the per-game log (``episodes.csv``), the processes it was trained in
(``RunHistory``, kept in ``latest.json``) and the learning curve downsampled from the log."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from barrel_lib.core.provenance import cpu_name


def append_games(episodes_csv: Path, timesteps: int, games: list[dict[str, float]]) -> None:
    """Append finished games (SB3 ``info["episode"]``: raw score ``r``, length ``l``) to the game log."""
    with episodes_csv.open("a", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")  # the line end truncate_log's rewrite uses
        for ep in games:
            writer.writerow([timesteps, ep["r"], ep["l"], round(time.time(), 1)])

PAUSE_GAP = 120.0  # seconds between two env steps that only a stopped process shows (a PPO update takes a few)


class RunHistory:
    """The processes a run was trained in: per segment its steps, seconds, precision and CPU.

    Kept in ``latest.json`` beside the step count, so it travels with a parked run and ends in the sidecar
    (wall time, throughput and precision of every stretch of the run). ``seconds`` leaves out the time the
    process was stopped (README: the queue is paused with SIGSTOP for benchmarks): a gap of more than
    ``PAUSE_GAP`` between two ``tick`` calls is counted in ``paused_seconds`` instead.
    """

    def __init__(self, run_dir: Path) -> None:
        marker = run_dir / "latest.json"
        self.segments: list[dict[str, Any]] = json.loads(marker.read_text()).get("segments", []) if marker.exists() else []
        self._t0 = self._last = 0.0
        self._paused = 0.0

    def start(self, step: int, precision: str) -> None:
        """A process starts training at ``step``; segments after that step were trained again, so drop them."""
        self.segments = [s for s in self.segments if s["end_step"] <= step]
        self.segments.append({"start_step": step, "end_step": step, "seconds": 0.0, "precision": precision,
                              "cpu": cpu_name()})
        self._t0 = self._last = time.perf_counter()
        self._paused = 0.0

    def tick(self, now: float | None = None) -> None:
        """One env step went by; a gap of more than ``PAUSE_GAP`` since the last one was a pause."""
        now = time.perf_counter() if now is None else now
        if now - self._last > PAUSE_GAP:
            self._paused += now - self._last
        self._last = now

    def update(self, step: int) -> None:
        """The current segment reached ``step``."""
        if self.segments:
            self.tick()
            self.segments[-1].update(end_step=step, seconds=round(time.perf_counter() - self._t0 - self._paused, 1),
                                     paused_seconds=round(self._paused, 1))

    def summary(self) -> dict[str, Any]:
        """Wall time, steps/s of the whole run and of its last segment, the precisions it used."""
        steps = sum(s["end_step"] - s["start_step"] for s in self.segments)
        seconds = sum(s["seconds"] for s in self.segments)
        last = self.segments[-1] if self.segments else None
        rate = lambda s: round((s["end_step"] - s["start_step"]) / s["seconds"], 1) if s["seconds"] else None
        return {"wall_seconds": round(seconds, 1), "steps_per_s": round(steps / seconds, 1) if seconds else None,
                "last_steps_per_s": rate(last) if last else None, "last_cpu": last["cpu"] if last else None,
                "precisions": sorted({s["precision"] for s in self.segments})}


def truncate_log(episodes_csv: Path, timesteps: int) -> int:
    """Drop the games logged after the checkpoint a run resumes from (that stretch is trained again).

    Returns how many rows it dropped; the log is rewritten atomically.
    """
    if not episodes_csv.exists():
        return 0
    df = pd.read_csv(episodes_csv)
    keep = df[df["timesteps"] <= timesteps]
    if len(keep) < len(df):
        tmp = episodes_csv.with_suffix(".tmp")
        keep.to_csv(tmp, index=False, lineterminator="\n")
        tmp.replace(episodes_csv)
    return len(df) - len(keep)


def curve_of(games: pd.DataFrame, points: int = 200) -> pd.DataFrame:
    """A per-game log downsampled to ``points`` rows of (timesteps, mean score of the games in that bin, games)."""
    df = games.copy()
    bins = np.linspace(0, (df["timesteps"].max() if len(df) else 0) + 1, points + 1)
    df["bin"] = np.digitize(df["timesteps"], bins)
    return df.groupby("bin").agg(timesteps=("timesteps", "max"), score=("score", "mean"), games=("score", "size"))


def learning_curve(episodes_csv: Path, out_csv: Path, points: int = 200) -> Path:
    """Downsample the per-game log to ``points`` rows (``curve_of``) and write them to ``out_csv``."""
    curve = curve_of(pd.read_csv(episodes_csv), points)
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    curve.to_csv(out_csv, index=False)
    return out_csv
