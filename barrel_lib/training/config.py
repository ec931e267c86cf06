"""``TrainConfig``: one training cell and how it runs, validated once; the CLI, the queue and the grid pass
nothing else. Its name, its files (run folder, park, checkpoint, curve) and whether it is done."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from barrel_lib.method.attacks import check_epsilon
from barrel_lib.training.checkpoints import MODELS_DIR, REPO_ROOT, CheckpointError, regime_name, verify_checkpoint
from barrel_lib.method.envs import check_game, fire_after_life_loss, gym_env_id
from barrel_lib.method.models import BAM_FORMS, check_arch
from barrel_lib.core.precision import check_precision
from barrel_lib.core.registry import PAPER_STEPS
from barrel_lib.training.ppo import ADV_EPSILON, ADV_PERIOD, ADV_STEPS, N_ENVS, PPO_HYPERPARAMS


# Run folders live outside the work tree, so a work tree laid anew keeps them; BARREL_RUNS_DIR moves them.
RUNS_DIR = Path(os.environ.get("BARREL_RUNS_DIR", Path.home() / ".local" / "share" / "barrel_lib" / "runs"))
TRAINING_DIR = REPO_ROOT / "data" / "training"
PARKED_DIR = REPO_ROOT / "data" / "partial"
DEFAULT_TIMESTEPS = PAPER_STEPS
RESUME_FILE = "latest.safetensors"  # a run's resume point: policy weights and Adam's state, no pickle
OLD_RESUME_FILE = "latest.zip"  # SB3's zip, as runs saved before: loading it unpickles code (``convert_zip``)
PARKED_FILES = (RESUME_FILE, "latest.json", "episodes.csv")  # what a run needs to resume, without TensorBoard logs
WEIGHTS_FROM = "weights_from"  # a park's latest.json key: the snapshot agent its weights are differences from
WEIGHTS_DELTA = "weights_delta"  # with WEIGHTS_FROM: the park's file of differences from the snapshot's weights (park)
DELTA_FILE = "latest.delta.safetensors"  # that file: each float16 weight's 16 bits minus the snapshot's, modulo 2**16
WEIGHTS_SHA256 = "weights_from_sha256"  # with WEIGHTS_DELTA: the snapshot file's sha256, so a changed one is refused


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

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """PPO's hyperparameters as a sidecar records them (and ``sidecar_mismatches`` checks them)."""
        return {**PPO_HYPERPARAMS, "n_envs": N_ENVS, "learning_rate_schedule": "linear", "clip_range_schedule": "linear",
                **({"adversarial": self.adv} if self.adversarial else {})}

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

    def park_base(self) -> Path | None:
        """The newest of the run's snapshot agents exported so far, if any: a compact park of the run stores its
        weights as differences from that snapshot's (``resume.park``): small numbers where training has moved the
        weights little since, which git's compression shrinks where it cannot shrink the weights themselves."""
        done = [path for path in map(self.snapshot_checkpoint, self.snapshots) if path.exists()]
        return done[-1] if done else None

    def resume_point(self, parked_only: bool = False) -> dict[str, Any] | None:
        """``latest.json`` of the run folder, else of the parked copy (only the parked one, the one in git,
        with ``parked_only``), with ``where`` it lies; None if there is none. A park by delta has no weights
        file of its own: its ``latest.json`` names the snapshot its differences are from (``WEIGHTS_FROM``)."""
        for folder in (self.parked,) if parked_only else (self.run_dir, self.parked):
            if not (folder / "latest.json").exists():
                continue
            marker = json.loads((folder / "latest.json").read_text())
            if any((folder / f).exists() for f in (RESUME_FILE, OLD_RESUME_FILE)) or WEIGHTS_FROM in marker:
                return {**marker, "where": str(folder)}
        return None


def check_resume_env(cfg: TrainConfig, marker: dict[str, Any]) -> None:
    """Refuse to resume a run trained in another env protocol (a resume point without the record predates
    the FIRE adapter: no FIRE after a life loss)."""
    trained = marker.get("fire_after_life_loss", False)
    if trained != cfg.fire:
        raise ValueError(f"{cfg.run_dir} was trained with fire_after_life_loss={trained}, its cell asks for {cfg.fire}: "
                         f"move the folder to {cfg.replace(fire=trained).run_dir} (the cell it belongs to, resumed "
                         f"with --fire {'yes' if trained else 'no'}), or away, to start this cell anew")


def sidecar_mismatches(cfg: TrainConfig, meta: dict[str, Any]) -> list[str]:
    """How a checkpoint's sidecar differs from the protocol of its cell (empty when it was trained as ``cfg``)."""
    want = {"game": cfg.game, "architecture": cfg.arch, "adversarial": cfg.adversarial, "seed": cfg.seed,
            "env_id": gym_env_id(cfg.game),
            "hyperparameters": cfg.hyperparameters}
    out = [f"{k}: sidecar {meta.get(k)!r}, cell {v!r}" for k, v in want.items() if meta.get(k) != v]
    if cfg.arch == "bam" and meta.get("bam_form", "sum") != cfg.bam_form:
        out.append(f"bam_form: sidecar {meta.get('bam_form', 'sum')!r}, cell {cfg.bam_form!r}")
    if meta.get("fire_after_life_loss", False) != cfg.fire:  # not recorded: trained before the FIRE adapter
        out.append(f"fire_after_life_loss: sidecar {meta.get('fire_after_life_loss', False)}, cell {cfg.fire}")
    if meta.get("timesteps", 0) < cfg.timesteps:
        out.append(f"timesteps: sidecar {meta.get('timesteps')}, cell budget {cfg.timesteps}")
    return out
