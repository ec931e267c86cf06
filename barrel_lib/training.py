"""PPO training of the paper's four regimes (SB3 PPO, RL Zoo Atari hyperparameters), fast and resumable."""

from __future__ import annotations

import csv
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from tqdm.auto import tqdm

from barrel_lib.attacks import pgd_policy
from barrel_lib.checkpoints import MODELS_DIR, REPO_ROOT, checkpoint_path, regime_name, save_checkpoint
from barrel_lib.envs import Backend, check_game, gym_env_id, make_vec_env
from barrel_lib.evaluation import evaluate
from barrel_lib.models import policy_kwargs

RUNS_DIR = REPO_ROOT / "runs"
TRAINING_DIR = REPO_ROOT / "data" / "training"
PARKED_DIR = REPO_ROOT / "data" / "partial"
PARKED_FILES = ("latest.zip", "latest.json", "episodes.csv")  # what a run needs to resume, without TensorBoard logs
N_ENVS = 8
PPO_HYPERPARAMS: dict[str, Any] = {  # RL Zoo's atari entry for PPO
    "n_steps": 128,
    "n_epochs": 4,
    "batch_size": 256,
    "learning_rate": 2.5e-4,
    "clip_range": 0.1,
    "vf_coef": 0.5,
    "ent_coef": 0.01,
}
ADV_PERIOD, ADV_EPSILON, ADV_STEPS = 10, 0.1, 40


class AdversarialObservations(VecEnvWrapper):
    """Every ``period``-th observation batch the agent sees is replaced by PGD examples against its policy.

    The label is the policy's current argmax action. Attacked batches come back as float32 in [0, 255].
    Set ``policy`` before stepping.
    """

    def __init__(self, venv: VecEnv, period: int = ADV_PERIOD, epsilon: float = ADV_EPSILON, steps: int = ADV_STEPS) -> None:
        super().__init__(venv)
        self.period, self.epsilon, self.steps = period, epsilon, steps
        self.policy: torch.nn.Module | None = None
        self.count = 0
        self.attacked_steps: list[int] = []

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        """Count the observation batch and perturb it if it is a ``period``-th one."""
        self.count += 1
        if self.count % self.period:
            return obs
        if self.policy is None:
            raise RuntimeError("AdversarialObservations.policy must be set before stepping")
        self.attacked_steps.append(self.count)
        x = torch.as_tensor(obs, device=self.policy.device).float() / 255.0
        adv = pgd_policy(self.policy, x, self.epsilon, self.steps).adversarial
        return (adv * 255.0).cpu().numpy()

    def reset(self) -> np.ndarray:
        return self._observe(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        return self._observe(obs), rewards, dones, infos


def make_train_env(game: str, seed: int, adversarial: bool, backend: Backend = "envpool", **adv: Any) -> VecEnv:
    """The training vector env of a regime: 8 envs, life loss and clipping, PGD every 10th step if adversarial."""
    env = make_vec_env(game, n_envs=N_ENVS, seed=seed, training=True, backend=backend)
    return AdversarialObservations(env, **adv) if adversarial else env


def make_ppo(env: VecEnv, arch: str, seed: int, device: str = "auto", tensorboard_log: str | None = None) -> PPO:
    """SB3 PPO with the RL Zoo Atari hyperparameters (linear decay of lr and clip range) and our CNN."""
    hp = dict(PPO_HYPERPARAMS)
    hp["learning_rate"] = LinearSchedule(hp["learning_rate"], 0.0, 1.0)
    hp["clip_range"] = LinearSchedule(hp["clip_range"], 0.0, 1.0)
    model = PPO("CnnPolicy", env, seed=seed, device=device, tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs(arch), **hp)
    if isinstance(env, AdversarialObservations):
        env.policy = model.policy
    return model


class TrainingLog(BaseCallback):
    """Progress bar (steps/s, recent raw score, ETA), per-game CSV log and periodic resumable checkpoints."""

    def __init__(self, run_dir: Path, total: int, save_every: int) -> None:
        super().__init__()
        self.run_dir, self.total, self.save_every = run_dir, total, save_every
        self.episodes_csv = run_dir / "episodes.csv"
        self.bar: tqdm | None = None
        self.recent: list[float] = []
        self.last_save = 0

    def _on_training_start(self) -> None:
        self.last_save = self.num_timesteps
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", smoothing=0.05, dynamic_ncols=True)
        if not self.episodes_csv.exists():
            self.episodes_csv.write_text("timesteps,score,length,wall_time\n")

    def _on_step(self) -> bool:
        rows = [info["episode"] for info in self.locals["infos"] if "episode" in info]
        if rows:
            append_games(self.episodes_csv, self.num_timesteps, rows)
            self.recent = (self.recent + [ep["r"] for ep in rows])[-20:]
            self.bar.set_postfix(score=f"{np.mean(self.recent):.0f}")
        self.bar.update(self.num_timesteps - self.bar.n)
        if self.num_timesteps - self.last_save >= self.save_every:
            save_resume_point(self.model, self.run_dir)
            self.last_save = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def append_games(episodes_csv: Path, timesteps: int, games: list[dict[str, float]]) -> None:
    """Append finished games (SB3 ``info["episode"]``: raw score ``r``, length ``l``) to the game log."""
    with episodes_csv.open("a", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")  # the line end truncate_log's rewrite uses
        for ep in games:
            writer.writerow([timesteps, ep["r"], ep["l"], round(time.time(), 1)])


def save_resume_point(model: PPO, run_dir: Path) -> None:
    """Atomically write ``latest.zip`` (SB3 model with optimizer state) and its step count."""
    tmp = run_dir / "latest.tmp.zip"
    model.save(tmp)
    tmp.replace(run_dir / "latest.zip")
    (run_dir / "latest.json").write_text(json.dumps({"num_timesteps": model.num_timesteps}) + "\n")


def copy_resume_point(src: Path, dst: Path) -> Path:
    """Copy the files a run resumes from (``PARKED_FILES``) from folder ``src`` to folder ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    for name in PARKED_FILES:
        shutil.copy2(src / name, dst / name)
    return dst


def park(run_dir: Path, parked_dir: Path) -> Path:
    """Copy a run's resume point and game log to ``parked_dir`` (committed, so a fresh machine can resume)."""
    if not (run_dir / "latest.zip").exists():
        raise FileNotFoundError(f"{run_dir} has no latest.zip to park: train it first")
    return copy_resume_point(run_dir, parked_dir)


def unpark(parked_dir: Path, run_dir: Path) -> bool:
    """Seed an empty run folder from a parked copy, if there is one; True if it did."""
    if (run_dir / "latest.zip").exists() or not (parked_dir / "latest.zip").exists():
        return False
    copy_resume_point(parked_dir, run_dir)
    print(f"seeded {run_dir} from the parked run {parked_dir}", flush=True)
    return True


def discard_parked(parked_dir: Path, timesteps: int) -> None:
    """Delete a parked copy made obsolete by a run exported at ``timesteps`` (never one that got further)."""
    marker = parked_dir / "latest.json"
    if marker.exists() and json.loads(marker.read_text())["num_timesteps"] <= timesteps:
        shutil.rmtree(parked_dir)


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


def learning_curve(episodes_csv: Path, out_csv: Path, points: int = 200) -> Path:
    """Downsample the per-game log to ``points`` rows of (timesteps, mean score of the games in that bin)."""
    df = pd.read_csv(episodes_csv)
    bins = np.linspace(0, (df["timesteps"].max() if len(df) else 0) + 1, points + 1)
    df["bin"] = np.digitize(df["timesteps"], bins)
    curve = df.groupby("bin").agg(timesteps=("timesteps", "max"), score=("score", "mean"), games=("score", "size"))
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    curve.to_csv(out_csv, index=False)
    return out_csv


def train(
    game: str,
    arch: str,
    adversarial: bool,
    timesteps: int = 2_000_000,
    seed: int = 0,
    resume: bool = False,
    device: str = "auto",
    save_every: int = 50_000,
    eval_episodes: int = 10,
    runs_dir: Path = RUNS_DIR,
    models_dir: Path = MODELS_DIR,
    training_dir: Path = TRAINING_DIR,
    parked_dir: Path = PARKED_DIR,
    adv_period: int = ADV_PERIOD,
    adv_epsilon: float = ADV_EPSILON,
    adv_steps: int = ADV_STEPS,
) -> Path:
    """Train one regime to ``timesteps`` and export checkpoint and curve.

    With ``resume`` it continues ``runs/<Game>/<regime>/latest.zip``, or, if that is gone (a fresh machine),
    the parked copy in ``data/partial/<Game>/<regime>/``, which is deleted once the run is exported.
    """
    check_game(game)
    regime = regime_name(arch, adversarial)
    run_dir = Path(runs_dir) / game / regime
    parked = Path(parked_dir) / game / regime
    latest = run_dir / "latest.zip"
    if resume:
        unpark(parked, run_dir)
    if run_dir.exists() and not resume and latest.exists():
        raise FileExistsError(f"{run_dir} holds a run already: pass --resume to continue it, or delete the folder")
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(min(2, torch.get_num_threads()))
    adv = {"period": adv_period, "epsilon": adv_epsilon, "steps": adv_steps}
    env = make_train_env(game, seed, adversarial, **adv)
    if resume and latest.exists():
        model = PPO.load(latest, env=env, device=device, tensorboard_log=str(run_dir / "tb"))
        dropped = truncate_log(run_dir / "episodes.csv", model.num_timesteps)
        print(f"resuming {run_dir} at step {model.num_timesteps} of {timesteps}"
              f" ({dropped} games logged after that checkpoint dropped)", flush=True)
        if isinstance(env, AdversarialObservations):
            env.policy = model.policy
    else:
        model = make_ppo(env, arch, seed, device=device, tensorboard_log=str(run_dir / "tb"))
    remaining = timesteps - model.num_timesteps
    if remaining > 0:
        callback = TrainingLog(run_dir, timesteps, save_every)
        model.learn(remaining, callback=callback, reset_num_timesteps=False, tb_log_name="ppo")
        save_resume_point(model, run_dir)
    env.close()
    score = evaluate(model.policy.eval(), game, eval_episodes, seed=seed + 1000)
    meta = {
        "game": game, "architecture": arch, "regime": regime, "adversarial": adversarial,
        "env_id": gym_env_id(game), "backend": "envpool", "timesteps": int(model.num_timesteps), "seed": seed,
        "hyperparameters": {**PPO_HYPERPARAMS, "n_envs": N_ENVS, "learning_rate_schedule": "linear",
                            "clip_range_schedule": "linear", **({"adversarial": adv} if adversarial else {})},
        "evaluation": score,
    }
    out = checkpoint_path(game, regime, models_dir)
    save_checkpoint(model.policy, out, meta)
    learning_curve(run_dir / "episodes.csv", Path(training_dir) / game / f"{regime}.csv")
    discard_parked(parked, model.num_timesteps)
    return out
