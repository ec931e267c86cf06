"""PPO training of the paper's four regimes (SB3 PPO, RL Zoo Atari hyperparameters), fast and resumable."""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import json
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from tqdm.auto import tqdm

from barrel_lib.attacks import check_epsilon, pgd_policy
from barrel_lib.checkpoints import (MODELS_DIR, REPO_ROOT, SHIP_WEIGHTS, CheckpointError, read_sidecar, regime_name,
                                   round_weights, save_checkpoint, verify_checkpoint, weights)
from barrel_lib.envs import Backend, check_game, fire_after_life_loss, gym_env_id, make_vec_env
from barrel_lib.evaluation import Games, evaluate
from barrel_lib.models import BAM_FORMS, build_policy, check_arch, policy_kwargs
from barrel_lib.precision import check_precision, choose_precision, cpu_has_bf16
from barrel_lib.provenance import cpu_name

# Run folders live outside the work tree, so a work tree laid anew keeps them; BARREL_RUNS_DIR moves them.
RUNS_DIR = Path(os.environ.get("BARREL_RUNS_DIR", Path.home() / ".local" / "share" / "barrel_lib" / "runs"))
TRAINING_DIR = REPO_ROOT / "data" / "training"
PARKED_DIR = REPO_ROOT / "data" / "partial"
RESUME_FILE = "latest.safetensors"  # a run's resume point: policy weights and Adam's state, no pickle
OLD_RESUME_FILE = "latest.zip"  # SB3's zip, as runs saved before: loading it unpickles code (``convert_zip``)
PARKED_FILES = (RESUME_FILE, "latest.json", "episodes.csv")  # what a run needs to resume, without TensorBoard logs
DEFAULT_TIMESTEPS = 2_000_000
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


def make_train_env(game: str, seed: int, adversarial: bool, backend: Backend = "envpool", fire: bool | None = None,
                   **adv: Any) -> VecEnv:
    """The training vector env of a regime: 8 envs, life loss and clipping, PGD every 10th step if adversarial;
    ``fire``: FIRE pressed after a life loss (default: in the games that wait for it, ``envs.FIRE_STALLED``)."""
    env = make_vec_env(game, n_envs=N_ENVS, seed=seed, training=True, backend=backend, fire=fire)
    return AdversarialObservations(env, **adv) if adversarial else env


class ChannelsLastRolloutBuffer(RolloutBuffer):
    """SB3's ``RolloutBuffer`` keeping image observations channels-last, (H, W, C) per state, in the dtype SB3
    keeps them in (the observation space's: uint8), and handing them to the policy as (N, C, H, W) views with
    channels-last strides. SB3's ``obs.float() / 255`` keeps that layout, so conv1 gets its input without the
    copy ``NatureCNN.conv1_activations`` makes otherwise: the same values in the same strides, so an update is
    bitwise the stock buffer's (``tests/test_training.py``); ``benchmarks.train_throughput --stock-buffer`` times both.
    As in the stock buffer, an attacked observation (float32 in [0, 255]) is stored as its floor in uint8
    (``benchmarks.adv_buffer_rounding`` measures what that changes)."""

    def reset(self) -> None:
        super().reset()
        if len(self.obs_shape) != 3:
            raise ValueError(f"ChannelsLastRolloutBuffer takes image observations (C, H, W), not {self.obs_shape}")
        c, h, w = self.obs_shape
        self.observations = np.zeros((self.buffer_size, self.n_envs, h, w, c), dtype=self.observations.dtype)

    def add(self, obs: np.ndarray, *args: Any, **kwargs: Any) -> None:
        super().add(np.moveaxis(obs, 1, -1), *args, **kwargs)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None):
        samples = super()._get_samples(batch_inds, env)
        return samples._replace(observations=samples.observations.permute(0, 3, 1, 2))


def make_ppo(env: VecEnv, arch: str, seed: int, device: str = "auto", tensorboard_log: str | None = None,
             precision: str = "float32", bam_form: str = "sum",
             rollout_buffer_class: type[RolloutBuffer] = ChannelsLastRolloutBuffer) -> PPO:
    """SB3 PPO with the RL Zoo Atari hyperparameters (linear decay of lr and clip range) and our CNN;
    ``rollout_buffer_class=RolloutBuffer``: SB3's own buffer (only to compare)."""
    hp = dict(PPO_HYPERPARAMS)
    hp["learning_rate"] = LinearSchedule(hp["learning_rate"], 0.0, 1.0)
    hp["clip_range"] = LinearSchedule(hp["clip_range"], 0.0, 1.0)
    model = PPO("CnnPolicy", env, seed=seed, device=device, tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs(arch, precision, bam_form), rollout_buffer_class=rollout_buffer_class, **hp)
    if isinstance(env, AdversarialObservations):
        env.policy = model.policy
    return model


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


class ResumeFormatError(RuntimeError):
    """A run folder holds a resume point in a format that is not loaded without an explicit step (an SB3 zip)."""


def resume_tensors(model: PPO, optimizer: bool = True) -> dict[str, torch.Tensor]:
    """What a run resumes from, as plain tensors: the policy's weights (``policy/<name>``, SB3's aliases of the
    shared extractor left out) and, with ``optimizer``, Adam's state per parameter (``optimizer/<i>/<name>``)."""
    out = {f"policy/{k}": v for k, v in weights(model.policy).items()}
    if optimizer:
        for i, state in model.policy.optimizer.state_dict()["state"].items():
            for name, t in state.items():
                out[f"optimizer/{i}/{name}"] = torch.as_tensor(t).detach().cpu().contiguous()
    return out


def resume_steps(path: Path) -> int:
    """The step count a resume point holds (its own metadata), without loading its tensors."""
    from safetensors import safe_open

    with safe_open(str(path), "pt") as f:
        return int((f.metadata() or {})["num_timesteps"])


def save_resume_point(model: PPO, run_dir: Path, history: RunHistory | None = None,
                      env: dict[str, Any] | None = None) -> None:
    """Atomically write ``latest.safetensors`` (weights and Adam's state, its step count in its metadata) and
    ``latest.json`` (step count, update count, precision, the run history and ``env``, the env protocol it trains
    in, which a resume checks), the JSON last. Nothing in either is code: a resume unpickles nothing."""
    from safetensors.torch import save_file

    tmp = run_dir / f".{RESUME_FILE}.tmp"
    save_file(resume_tensors(model), str(tmp), metadata={"num_timesteps": str(model.num_timesteps)})
    tmp.replace(run_dir / RESUME_FILE)
    history = history or RunHistory(run_dir)
    history.update(model.num_timesteps)
    marker = {"num_timesteps": model.num_timesteps, "n_updates": model._n_updates,
              "precision": model.policy.features_extractor.precision, **(env or {}), "segments": history.segments}
    tmp_json = run_dir / "latest.tmp.json"
    tmp_json.write_text(json.dumps(marker) + "\n")
    tmp_json.replace(run_dir / "latest.json")


def load_resume_point(cfg: "TrainConfig", env: VecEnv, run_dir: Path | None = None) -> PPO:
    """A PPO model at a run's resume point: built anew for ``cfg`` (``make_ppo``, in the precision the run computes
    in), the policy's weights and Adam's state loaded from ``latest.safetensors`` (float16 weights of a compact park
    load into the float32 parameters; a park without Adam's state starts fresh moments), its step and update
    counts from ``latest.json``. No pickle: an SB3 zip is refused with the command that converts it."""
    from safetensors.torch import load_file

    run_dir = Path(run_dir or cfg.run_dir)
    path, marker = run_dir / RESUME_FILE, json.loads((run_dir / "latest.json").read_text())
    if not path.exists():
        raise ResumeFormatError(
            f"{run_dir} holds its resume point as an SB3 zip ({OLD_RESUME_FILE}), which unpickles code when loaded: convert "
            f"it once, if you trust where it came from, with `python -m barrel_lib.train --convert-zip {run_dir}`")
    steps = resume_steps(path)
    if steps != marker["num_timesteps"]:
        raise ResumeFormatError(f"{path} holds step {steps} but latest.json says {marker['num_timesteps']}: "
                                "the run was killed between the two writes; delete latest.json's folder's stray file or restore a park")
    tensors = load_file(str(path))
    model = make_ppo(env, cfg.arch, cfg.seed, cfg.device, str(run_dir / "tb"), marker.get("precision", "float32"),
                     cfg.bam_form)
    policy = {k.removeprefix("policy/"): v for k, v in tensors.items() if k.startswith("policy/")}
    missing, unexpected = model.policy.load_state_dict(policy, strict=False)
    if unexpected or any(not k.startswith(("pi_features_extractor.", "vf_features_extractor.")) for k in missing):
        raise ResumeFormatError(f"{path} does not fit a {cfg.arch} policy: missing {missing}, unexpected {unexpected}")
    state: dict[int, dict[str, torch.Tensor]] = {}
    for k, v in tensors.items():
        if k.startswith("optimizer/"):
            _, i, name = k.split("/", 2)
            state.setdefault(int(i), {})[name] = v
    if state:
        sd = model.policy.optimizer.state_dict()
        model.policy.optimizer.load_state_dict({**sd, "state": state})
    model.num_timesteps, model._n_updates = steps, int(marker.get("n_updates", 0))
    return model


def convert_zip(folder: Path) -> Path:
    """Convert an SB3 zip resume point (``latest.zip``, as runs saved before) into ``latest.safetensors``, once:
    this loads the zip with ``PPO.load``, which unpickles its ``data`` record, so only do it for a zip you trust.
    ``latest.json`` keeps its history (and gains the update count); the zip is kept as ``latest.zip.converted``."""
    from safetensors.torch import save_file

    folder = Path(folder)
    zip_path, marker_path = folder / OLD_RESUME_FILE, folder / "latest.json"
    if not zip_path.exists():
        raise FileNotFoundError(f"{folder} has no {OLD_RESUME_FILE} to convert")
    print(f"convert: loading {zip_path} with PPO.load, which unpickles code from it (only for a zip you trust)", flush=True)
    model = PPO.load(zip_path, device="cpu", custom_objects={"rollout_buffer_class": ChannelsLastRolloutBuffer})
    marker = json.loads(marker_path.read_text())
    if marker["num_timesteps"] != model.num_timesteps:
        raise ResumeFormatError(f"{zip_path} holds step {model.num_timesteps} but latest.json says {marker['num_timesteps']}")
    has_moments = bool(model.policy.optimizer.state_dict()["state"])
    tmp = folder / f".{RESUME_FILE}.tmp"
    save_file(resume_tensors(model, has_moments), str(tmp), metadata={"num_timesteps": str(model.num_timesteps)})
    tmp.replace(folder / RESUME_FILE)
    marker["n_updates"] = model._n_updates
    marker_path.write_text(json.dumps(marker) + "\n")
    zip_path.replace(folder / f"{OLD_RESUME_FILE}.converted")
    return folder / RESUME_FILE


def copy_resume_point(src: Path, dst: Path) -> Path:
    """Copy the files a run resumes from (``PARKED_FILES``) from folder ``src`` to folder ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    for name in PARKED_FILES:
        shutil.copy2(src / name, dst / name)
    return dst


PARK_WEIGHTS = torch.float16  # how a compact park stores the policy's weights (see ``compact_resume_point``)


def compact_resume_point(path: Path, weights: torch.dtype | None = PARK_WEIGHTS) -> None:
    """Rewrite a resume point in place as a compact park: Adam's state dropped and the policy's weights stored in
    float16. A resume from it starts fresh Adam moments, as a new optimizer would, with float32 weights again
    (``load_state_dict`` copies into the float32 parameters); it is about a sixth of a full one. ``weights=None``
    keeps them in float32.

    Why the moments can go (``python -m benchmarks.resume_fidelity --game MsPacman --arch nature --warm 100000
    --steps 200000``, AMD EPYC): cut at 100k of a 300k run, the weights-only resume scored as the full one did over
    the next 200k steps, and any resume diverges (final policy 0.057 nats of KL from the uninterrupted one's, the
    full resume's 0.029) without it showing in the scores. Why float16 weights do
    (``python -m benchmarks.park_precision``): the rounding moves the policy by a KL some seven orders of magnitude
    below what 80,000 steps of training move it, and changes no argmax action on the probe states."""
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    with safe_open(str(path), "pt") as f:
        metadata = f.metadata()
    tensors = {k: (v.to(weights) if weights is not None and v.is_floating_point() else v)
               for k, v in load_file(str(path)).items() if k.startswith("policy/")}
    tmp = path.with_name(f".{path.name}.compact.tmp")
    save_file(tensors, str(tmp), metadata=metadata)
    tmp.replace(path)


def park(run_dir: Path, parked_dir: Path, compact: bool = True, tries: int = 3) -> Path:
    """Copy a run's resume point and game log to ``parked_dir`` (committed, so a fresh machine can resume);
    ``compact`` (the default) drops Adam's state from the copy and stores its weights in float16
    (``compact_resume_point``).

    A run that is training saves while it is copied now and then (weights and ``latest.json`` one after the
    other): the copy is checked (the resume point's own step count against ``latest.json``'s) and taken again, up
    to ``tries`` times; it is refused if the two never agree."""
    if not (run_dir / RESUME_FILE).exists():
        raise FileNotFoundError(f"{run_dir} has no {RESUME_FILE} to park: train it first"
                                + (f" (or convert its {OLD_RESUME_FILE}: --convert-zip {run_dir})" if (run_dir / OLD_RESUME_FILE).exists() else ""))
    for _ in range(tries):
        copy_resume_point(run_dir, parked_dir)
        in_file = resume_steps(parked_dir / RESUME_FILE)
        in_json = json.loads((parked_dir / "latest.json").read_text())["num_timesteps"]
        if in_file == in_json:
            break
        time.sleep(1)
    else:
        raise RuntimeError(f"parking {run_dir}: the copied {RESUME_FILE} holds step {in_file} but latest.json says {in_json} "
                           f"after {tries} tries (the run saved meanwhile); park again right after a save")
    if compact:
        compact_resume_point(parked_dir / RESUME_FILE)
    (parked_dir / OLD_RESUME_FILE).unlink(missing_ok=True)  # a park converted from a zip keeps no zip
    return parked_dir


def unpark(parked_dir: Path, run_dir: Path) -> bool:
    """Seed an empty run folder from a parked copy, if there is one; True if it did."""
    if (run_dir / RESUME_FILE).exists() or (run_dir / OLD_RESUME_FILE).exists() or not (parked_dir / RESUME_FILE).exists():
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


@dataclass(frozen=True)
class TrainConfig:
    """One training run: the cell it trains (``game`` to ``adv_steps``) and how it runs (the rest).

    Validated once, here; the CLI, the queue and the grid build one of these and pass nothing else. A
    cell with the paper's protocol (seed 0, 2M steps, PGD eps 0.1 every 10th step with 40 steps) is named
    by its regime (``data/models/<Game>/<regime>.safetensors``); any other cell adds what differs
    (``bam_adv-seed1-t10000000``).
    """

    game: str
    arch: str
    adversarial: bool = False
    seed: int = 0
    timesteps: int = DEFAULT_TIMESTEPS
    adv_period: int = ADV_PERIOD
    adv_epsilon: float = ADV_EPSILON
    adv_steps: int = ADV_STEPS
    bam_form: str = field(default="sum", metadata={"help": "BAM's gate: sum (BAM paper) or product (BAM's code)"})
    fire: bool | None = field(default=None, metadata={
        "help": "press FIRE for the agent after a life loss: yes/no (default: in games that wait for it, Breakout)",
        "parse": "bool"})
    device: str = field(default="auto", metadata={"help": "auto (CUDA if present), cpu or cuda"})
    precision: str = field(default="auto", metadata={"help": "auto (per machine), float32 or bfloat16"})
    save_every: int = field(default=50_000, metadata={"help": "steps between resume points"})
    snapshots: tuple[int, ...] = field(default=(), metadata={
        "help": "steps at which the run's policy is also exported as a snapshot agent (comma-separated)",
        "parse": "steps"})
    eval_episodes: int = 10
    runs_dir: Path = RUNS_DIR
    models_dir: Path = MODELS_DIR
    training_dir: Path = TRAINING_DIR
    parked_dir: Path = PARKED_DIR

    IDENTITY = ("game", "arch", "adversarial", "seed", "timesteps", "adv_period", "adv_epsilon", "adv_steps", "bam_form",
                "fire")

    def __post_init__(self) -> None:
        check_game(self.game)
        object.__setattr__(self, "fire", fire_after_life_loss(self.game, self.fire))
        check_arch(self.arch)
        check_precision(self.precision)
        if self.bam_form not in BAM_FORMS:
            raise ValueError(f"unknown BAM form {self.bam_form!r}; valid: {', '.join(BAM_FORMS)}")
        if self.bam_form != "sum" and self.arch != "bam":
            raise ValueError("bam_form applies to --arch bam only")
        for name in ("timesteps", "save_every", "eval_episodes", "adv_period", "adv_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        check_epsilon(self.adv_epsilon)
        snaps = tuple(sorted({int(step) for step in self.snapshots}))
        if any(not 0 < step < self.timesteps for step in snaps):
            raise ValueError(f"snapshots must lie between 0 and the budget ({self.timesteps:,}) steps, got {list(snaps)}")
        object.__setattr__(self, "snapshots", snaps)
        for name in ("runs_dir", "models_dir", "training_dir", "parked_dir"):
            object.__setattr__(self, name, Path(getattr(self, name)))

    def replace(self, **changes: Any) -> "TrainConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def regime(self) -> str:
        return regime_name(self.arch, self.adversarial)

    @property
    def name(self) -> str:
        """The cell's file name: its regime, plus whatever differs from the paper's protocol."""
        parts = [self.regime]
        if self.seed != 0:
            parts.append(f"seed{self.seed}")
        if self.timesteps != DEFAULT_TIMESTEPS:
            parts.append(f"t{self.timesteps}")
        if self.adversarial and (self.adv_period, self.adv_epsilon, self.adv_steps) != (ADV_PERIOD, ADV_EPSILON, ADV_STEPS):
            parts.append(f"pgd{self.adv_period}x{self.adv_epsilon:g}x{self.adv_steps}")
        if self.bam_form != "sum":
            parts.append(f"bam{self.bam_form}")
        if self.fire != fire_after_life_loss(self.game):
            parts.append("fire" if self.fire else "nofire")
        return "-".join(parts)

    @property
    def run_dir(self) -> Path:
        return self.runs_dir / self.game / self.name

    @property
    def parked(self) -> Path:
        return self.parked_dir / self.game / self.name

    @property
    def checkpoint(self) -> Path:
        return self.models_dir / self.game / f"{self.name}.safetensors"

    def snapshot_checkpoint(self, step: int) -> Path:
        """Where the run's policy at ``step`` is exported: ``<name>-at<step>.safetensors`` beside the cell's."""
        return self.models_dir / self.game / f"{self.name}-at{step}.safetensors"

    @property
    def curve(self) -> Path:
        return self.training_dir / self.game / f"{self.name}.csv"

    @property
    def env(self) -> dict[str, Any]:
        """The env protocol beyond the game, as resume points and sidecars record it."""
        return {"fire_after_life_loss": self.fire}

    @property
    def adv(self) -> dict[str, Any]:
        return {"period": self.adv_period, "epsilon": self.adv_epsilon, "steps": self.adv_steps}

    def command(self) -> str:
        """The command line that trains this cell."""
        cmd = f"python -m barrel_lib.train --game {self.game} --arch {self.arch}" + (" --adv" if self.adversarial else "")
        defaults = TrainConfig(self.game, self.arch, self.adversarial)
        for name in self.IDENTITY[3:]:
            if name.startswith("adv_") and not self.adversarial:
                continue  # PGD settings matter only with --adv (as in ``name``)
            value = getattr(self, name)
            if value != getattr(defaults, name):
                cmd += f" --{name.replace('_', '-')} {('yes' if value else 'no') if isinstance(value, bool) else value}"
        return cmd

    def is_done(self) -> bool:
        """The cell's checkpoint is exported at its full budget, trained in the cell's env protocol, and verified
        (weights as their sha256 says, identity as its digest says)."""
        if not self.checkpoint.exists() or not self.checkpoint.with_suffix(".json").exists():
            return False
        try:
            return not sidecar_mismatches(self, verify_checkpoint(self.checkpoint))
        except CheckpointError:
            return False

    def damage(self) -> str | None:
        """Why the cell's checkpoint cannot be trusted (corrupted weights, an edited or missing sidecar), or None
        when it verifies or there is none."""
        if not self.checkpoint.exists() and not self.checkpoint.with_suffix(".json").exists():
            return None
        try:
            verify_checkpoint(self.checkpoint)
        except CheckpointError as err:
            return str(err)
        return None

    def resume_point(self, parked_only: bool = False) -> dict[str, Any] | None:
        """``latest.json`` of the run folder, else of the parked copy (only the parked one, the one in git,
        with ``parked_only``), with ``where`` it lies; None if there is none."""
        for folder in (self.parked,) if parked_only else (self.run_dir, self.parked):
            if (folder / "latest.json").exists() and any((folder / f).exists() for f in (RESUME_FILE, OLD_RESUME_FILE)):
                return {**json.loads((folder / "latest.json").read_text()), "where": str(folder)}
        return None


def check_resume_env(cfg: TrainConfig, marker: dict[str, Any]) -> None:
    """Refuse to resume a run trained in another env protocol (a resume point without the record predates
    the FIRE adapter: no FIRE after a life loss)."""
    trained = marker.get("fire_after_life_loss", False)
    if trained != cfg.fire:
        raise ValueError(f"{cfg.run_dir} was trained with fire_after_life_loss={trained}, its cell asks for {cfg.fire}: "
                         f"move the folder to {cfg.replace(fire=trained).run_dir} (the cell it belongs to, resumed "
                         f"with --fire {'yes' if trained else 'no'}), or away, to start this cell anew")


class RunLocked(RuntimeError):
    """Another process holds the lock of a run folder or of the queue."""


@contextmanager
def exclusive(lock_file: Path, what: str) -> Iterator[None]:
    """Hold an exclusive lock on ``lock_file`` (released when the process dies, even by kill -9)."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    fh = lock_file.open("a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "unknown"
        fh.close()
        raise RunLocked(f"{what} is already running (pid {holder}, lock {lock_file}): "
                        "wait for it, or stop it first (a killed run resumes with --resume)") from None
    fh.seek(0)
    fh.truncate()
    fh.write(str(os.getpid()))
    fh.flush()
    try:
        yield
    finally:
        fh.close()


class PrecisionUnavailable(RuntimeError):
    """A resume point computes in bfloat16 and this CPU has no bf16 instructions."""


def set_precision(model: PPO, precision: str) -> None:
    """Switch a model's CNN precision, in the module and in the kwargs its next save records."""
    model.policy.features_extractor.precision = precision
    model.policy_kwargs.setdefault("features_extractor_kwargs", {})["precision"] = precision


def resume_precision(model: PPO, requested: str) -> str:
    """The precision a resumed run goes on in: its own, unless another is asked for explicitly, or unless it is
    bfloat16, ``requested`` is ``auto`` and this CPU has no bf16 instructions: then float32, as ``auto`` would
    choose here (bf16 and float32 learn alike, ``benchmarks.precision_parity``); the switch is recorded in the
    run's segments. An explicit ``bfloat16`` on such a CPU raises ``PrecisionUnavailable``."""
    stored = model.policy.features_extractor.precision
    emulated = stored == "bfloat16" and model.device.type == "cpu" and not cpu_has_bf16()
    if requested == "auto" and emulated:
        requested = "float32"
        print(f"{cpu_name()} has no bf16 instructions (bfloat16 emulated about 10x slower): going on in float32", flush=True)
    if requested != "auto" and requested != stored:
        print(f"switching precision {stored} -> {requested} at step {model.num_timesteps} (recorded)", flush=True)
        set_precision(model, requested)
        return requested
    if emulated:
        raise PrecisionUnavailable(
            f"this run computes in bfloat16, which {cpu_name()} emulates about 10x slower: resume it on a CPU "
            "with avx512_bf16 or AMX, or pass --precision float32 (or auto) to go on in float32 (the switch is recorded)")
    return stored


def float32_policy(model: PPO, arch: str, bam_form: str = "sum"):
    """A float32 copy of a model's policy in eval mode: what is exported and evaluated."""
    policy = build_policy(arch, int(model.action_space.n), bam_form)
    policy.load_state_dict(weights(model.policy), strict=False)
    return policy.eval()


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


def export(cfg: TrainConfig, model: PPO) -> Path:
    """Evaluate a trained model in float32 (sampled and argmax actions) and write checkpoint, sidecar, curve.
    The checkpoint stores the weights in float16 (``checkpoints.SHIP_WEIGHTS``: half the bytes in git); the
    evaluation runs on those rounded weights, the policy the checkpoint loads as."""
    policy = round_weights(float32_policy(model, cfg.arch, cfg.bam_form))
    save_checkpoint(policy, cfg.checkpoint, export_meta(cfg, model, policy, RunHistory(cfg.run_dir)), SHIP_WEIGHTS)
    learning_curve(cfg.run_dir / "episodes.csv", cfg.curve)
    discard_parked(cfg.parked, model.num_timesteps)
    return cfg.checkpoint


def export_snapshot(cfg: TrainConfig, model: PPO, step: int, history: RunHistory) -> Path:
    """Export the policy of a run in progress as a snapshot agent, as ``export`` ships a finished one (float16
    weights, both evaluations), at ``cfg.snapshot_checkpoint(step)``; the learning curve up to it goes beside.
    The state of the run's random generators is kept, so the run goes on drawing what it would have drawn."""
    path = cfg.snapshot_checkpoint(step)
    with torch.random.fork_rng(devices=[]):
        np_state = np.random.get_state()
        policy = round_weights(float32_policy(model, cfg.arch, cfg.bam_form))
        meta = {**export_meta(cfg, model, policy, history), "cell": path.stem, "snapshot_of": cfg.name,
                "snapshot_step": int(step)}
        np.random.set_state(np_state)
    save_checkpoint(policy, path, meta, SHIP_WEIGHTS)
    learning_curve(cfg.run_dir / "episodes.csv", cfg.training_dir / cfg.game / f"{path.stem}.csv")
    print(f"snapshot of {cfg.game} {cfg.name} at step {model.num_timesteps:,}: {path} "
          f"(eval {meta['evaluation']['mean']:.1f} sampled, {meta['evaluation_argmax']['mean']:.1f} argmax)", flush=True)
    return path


def export_meta(cfg: TrainConfig, model: PPO, policy, history: RunHistory) -> dict[str, Any]:
    """A shipped agent's sidecar without the checkpoint's own fields: cell, protocol, provenance of the run and
    the two evaluations of ``policy`` (10 whole games, seed ``cfg.seed + 1000``, sampled and argmax)."""
    games = Games(cfg.game, cfg.eval_episodes, seed=cfg.seed + 1000, fire=cfg.fire)
    return {
        "game": cfg.game, "architecture": cfg.arch, "regime": cfg.regime, "cell": cfg.name,
        "adversarial": cfg.adversarial, "env_id": gym_env_id(cfg.game), "backend": "envpool",
        "timesteps": int(model.num_timesteps), "seed": cfg.seed,
        "hyperparameters": {**PPO_HYPERPARAMS, "n_envs": N_ENVS, "learning_rate_schedule": "linear",
                            "clip_range_schedule": "linear", **({"adversarial": cfg.adv} if cfg.adversarial else {})},
        "precision": model.policy.features_extractor.precision,
        **({"bam_form": cfg.bam_form} if cfg.arch == "bam" else {}),
        **cfg.env,
        "training": {**history.summary(), "segments": history.segments},
        "command": cfg.command(),
        "evaluation": evaluate(policy, games),
        "evaluation_argmax": evaluate(policy, games, deterministic=True),
    }


def sidecar_mismatches(cfg: TrainConfig, meta: dict[str, Any]) -> list[str]:
    """How a checkpoint's sidecar differs from the protocol of its cell (empty when it was trained as ``cfg``)."""
    want = {"game": cfg.game, "architecture": cfg.arch, "adversarial": cfg.adversarial, "seed": cfg.seed,
            "env_id": gym_env_id(cfg.game),
            "hyperparameters": {**PPO_HYPERPARAMS, "n_envs": N_ENVS, "learning_rate_schedule": "linear",
                                "clip_range_schedule": "linear", **({"adversarial": cfg.adv} if cfg.adversarial else {})}}
    out = [f"{k}: sidecar {meta.get(k)!r}, cell {v!r}" for k, v in want.items() if meta.get(k) != v]
    if cfg.arch == "bam" and meta.get("bam_form", "sum") != cfg.bam_form:
        out.append(f"bam_form: sidecar {meta.get('bam_form', 'sum')!r}, cell {cfg.bam_form!r}")
    if meta.get("fire_after_life_loss", False) != cfg.fire:  # not recorded: trained before the FIRE adapter
        out.append(f"fire_after_life_loss: sidecar {meta.get('fire_after_life_loss', False)}, cell {cfg.fire}")
    if meta.get("timesteps", 0) < cfg.timesteps:
        out.append(f"timesteps: sidecar {meta.get('timesteps')}, cell budget {cfg.timesteps}")
    return out


def add_argmax_evaluation(cfg: TrainConfig) -> dict[str, Any]:
    """Give a shipped checkpoint exported before both evaluations were recorded its argmax one (same seed)."""
    from barrel_lib.checkpoints import load_checkpoint

    policy, meta = load_checkpoint(cfg.checkpoint, cfg.arch)
    if "evaluation_argmax" not in meta:
        meta["evaluation_argmax"] = evaluate(policy, Games.from_record(cfg.game, meta["evaluation"]), deterministic=True)
        sidecar = cfg.checkpoint.with_suffix(".json")
        sidecar.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return meta["evaluation_argmax"]
