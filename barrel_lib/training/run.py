"""``train``: one cell to its budget, resumed where it stopped, then exported; the callback that logs games,
saves resume points and takes snapshots on the way."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from tqdm.auto import tqdm

from barrel_lib.core.precision import choose_precision
from barrel_lib.training.config import OLD_RESUME_FILE, RESUME_FILE, TrainConfig, check_resume_env
from barrel_lib.training.export import export, export_snapshot
from barrel_lib.training.history import RunHistory, append_games, truncate_log
from barrel_lib.training.locks import exclusive
from barrel_lib.training.ppo import AdversarialObservations, make_ppo, make_train_env
from barrel_lib.training.resume import (PrecisionUnavailable, ResumeFormatError, load_resume_point, resume_precision,
                                         save_resume_point, unpark)


class TrainingLog(BaseCallback):
    """Progress bar (steps/s, recent raw score, ETA), per-game CSV log and periodic resumable checkpoints."""

    def __init__(self, run_dir: Path, total: int, save_every: int, env: dict[str, Any] | None = None,
                 snapshots: dict[int, Callable[[PPO, int, "RunHistory"], Any]] | None = None) -> None:
        super().__init__()
        self.run_dir, self.total, self.save_every, self.env = run_dir, total, save_every, env or {}
        self.snapshots = dict(snapshots or {})  # step -> what to do with the model once it reaches that step
        self.episodes_csv = run_dir / "episodes.csv"
        self.bar: tqdm | None = None
        self.recent: list[float] = []
        self.last_save = 0
        self.history = RunHistory(run_dir)

    def _on_training_start(self) -> None:
        self.last_save = self.num_timesteps
        self.history.start(self.num_timesteps, self.model.policy.features_extractor.precision)
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", smoothing=0.05, dynamic_ncols=True)
        if not self.episodes_csv.exists():
            self.episodes_csv.write_text("timesteps,score,length,wall_time\n")

    def _on_step(self) -> bool:
        self.history.tick()
        rows = [info["episode"] for info in self.locals["infos"] if "episode" in info]
        if rows:
            append_games(self.episodes_csv, self.num_timesteps, rows)
            self.recent = (self.recent + [ep["r"] for ep in rows])[-20:]
            self.bar.set_postfix(score=f"{np.mean(self.recent):.0f}")
        self.bar.update(self.num_timesteps - self.bar.n)
        for step in [step for step in self.snapshots if self.num_timesteps >= step]:
            self.history.update(self.num_timesteps)
            self.snapshots.pop(step)(self.model, self.num_timesteps, self.history)  # before a save: a saved step has it
        if self.num_timesteps - self.last_save >= self.save_every:
            save_resume_point(self.model, self.run_dir, self.history, self.env)
            self.last_save = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def train(cfg: TrainConfig, resume: bool = False) -> Path:
    """Train one cell to its budget and export checkpoint, sidecar and learning curve.

    With ``resume`` it continues the run folder's resume point (``load_resume_point``), or, if that is gone (a fresh machine),
    the parked copy under ``parked_dir``, which is deleted once the run is exported. Without ``resume`` an
    existing run is refused. Two processes never train one run: the second gets ``RunLocked``.
    """
    run_dir = cfg.run_dir
    held = any((run_dir / f).exists() for f in (RESUME_FILE, OLD_RESUME_FILE))
    with exclusive(cfg.runs_dir / cfg.game / f".{cfg.name}.lock", f"training of {cfg.game} {cfg.name}"):
        if resume:
            unpark(cfg.parked, run_dir)
        elif held:
            raise FileExistsError(f"{run_dir} holds a run already: pass --resume to continue it, or delete the folder")
        run_dir.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(min(2, torch.get_num_threads()))
        if any((run_dir / f).exists() for f in (RESUME_FILE, OLD_RESUME_FILE)):
            check_resume_env(cfg, json.loads((run_dir / "latest.json").read_text()))
            env = make_train_env(cfg.game, cfg.seed, cfg.adversarial, fire=cfg.fire, **cfg.adv)
            try:
                model = load_resume_point(cfg, env, run_dir)
                precision = resume_precision(model, cfg.precision)
            except (PrecisionUnavailable, ResumeFormatError):
                env.close()
                raise
            dropped = truncate_log(run_dir / "episodes.csv", model.num_timesteps)
            print(f"resuming {run_dir} at step {model.num_timesteps} of {cfg.timesteps} in {precision}"
                  f" ({dropped} games logged after that checkpoint dropped)", flush=True)
            if isinstance(env, AdversarialObservations):
                env.policy = model.policy
        else:
            precision, why = choose_precision(cfg.precision, "cuda" if cfg.device == "cuda" else "cpu",
                                              adversarial=cfg.adversarial)
            print(f"precision {precision}: {why}", flush=True)
            env = make_train_env(cfg.game, cfg.seed, cfg.adversarial, fire=cfg.fire, **cfg.adv)
            model = make_ppo(env, cfg.arch, cfg.seed, cfg.device, str(run_dir / "tb"), precision, cfg.bam_form)
        remaining = cfg.timesteps - model.num_timesteps
        if remaining > 0:
            snapshots = {step: (lambda m, at, hist, step=step: export_snapshot(cfg, m, step, hist)) for step in cfg.snapshots
                         if not cfg.snapshot_checkpoint(step).exists()}
            callback = TrainingLog(run_dir, cfg.timesteps, cfg.save_every, cfg.env, snapshots)
            model.learn(remaining, callback=callback, reset_num_timesteps=False, tb_log_name="ppo")
            save_resume_point(model, run_dir, callback.history, cfg.env)
        env.close()
        return export(cfg, model)
