"""Policy checkpoints as safetensors weights plus a JSON sidecar (no pickle), verified on load."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.method.envs import check_game
from barrel_lib.method.models import build_policy
from barrel_lib.core.paths import REPO_ROOT
from barrel_lib.core.provenance import git_commit, package_versions
from barrel_lib.core.registry import REGIMES

MODELS_DIR = REPO_ROOT / "data" / "models"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupted or does not match what was asked for."""


def regime_name(arch: str, adversarial: bool) -> str:
    """Regime name (``nature``, ``bam``, ``nature_adv``, ``bam_adv``) of an architecture and training mode."""
    return f"{arch}_adv" if adversarial else arch


MODEL_OPTIONS = {r"seed(\d+)": "--seed {}", r"t(\d+)": "--timesteps {}", r"bam(product)": "--bam-form {}",
                 r"at(\d+)": "--snapshots {}"}
"""Name suffixes of cells beyond the paper's grid (``bam_adv-bamproduct``, ``nature-seed1``), as the queue's
``TrainConfig.name`` writes them, with the training flag each stands for; ``-at<step>``: the snapshot a run
exported at that step (``TrainConfig.snapshot_checkpoint``)."""


def _option_flag(option: str) -> str | None:
    for pattern, flag in MODEL_OPTIONS.items():
        m = re.fullmatch(pattern, option)
        if m:
            return flag.format(m.group(1))
    return None


def check_regime(regime: str) -> str:
    """Return ``regime`` if valid (one of the paper's four, optionally with suffixes such as ``-bamproduct``,
    ``-seed1``, ``-t10000000``), else raise an error listing the valid ones."""
    base, *options = regime.split("-")
    if base not in REGIMES or any(_option_flag(o) is None for o in options):
        raise ValueError(f"unknown regime {regime!r}; valid regimes: {', '.join(REGIMES)}, optionally with the "
                         "suffixes -seed<N>, -t<steps>, -bamproduct, -at<step> (a snapshot)")
    return regime


def regime_arch(regime: str) -> tuple[str, bool]:
    """(architecture, adversarial) of a regime name."""
    return REGIMES[check_regime(regime).split("-")[0]]


def checkpoint_path(game: str, regime: str, root: Path = MODELS_DIR) -> Path:
    """``data/models/<Game>/<regime>.safetensors``."""
    return Path(root) / check_game(game) / f"{check_regime(regime)}.safetensors"


def train_command(game: str, regime: str) -> str:
    """The command that trains the checkpoint of a game and regime."""
    arch, adversarial = regime_arch(regime)
    options = "".join(f" {_option_flag(o)}" for o in regime.split("-")[1:])
    return f"python -m barrel_lib.train --game {game} --arch {arch}" + (" --adv" if adversarial else "") + options


def sha256(path: Path) -> str:
    """Hex sha256 of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


ALIASES = ("pi_features_extractor.", "vf_features_extractor.")  # SB3's views of the shared features_extractor


def weights(policy: ActorCriticPolicy) -> dict[str, torch.Tensor]:
    """The policy's tensors to store: its state dict without SB3's aliases of the shared extractor."""
    return {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items() if not k.startswith(ALIASES)}


SHIP_WEIGHTS = torch.float16  # how an exported checkpoint stores its weights (see ``round_weights``)


def round_weights(policy: ActorCriticPolicy, dtype: torch.dtype = SHIP_WEIGHTS) -> ActorCriticPolicy:
    """Round a float32 policy's floating-point weights to ``dtype`` and back, in place: the policy that a
    checkpoint stored in ``dtype`` loads as (``load_state_dict`` copies into float32 parameters), so an
    export evaluates exactly the weights it ships. float16 moves a trained policy by a KL of ~6e-9 and
    changes no argmax action on 512 probe states (``benchmarks.park_precision``), and halves the file."""
    with torch.no_grad():
        for t in policy.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.to(dtype))
    return policy


# what a sidecar says the weights are: the digest covers these with the weights' sha256, so an edited identity
# (another architecture or BAM form, another game's action count) is caught as surely as edited weights
IDENTITY_FIELDS = ("game", "architecture", "bam_form", "n_actions", "regime", "cell", "adversarial", "timesteps")


def identity_digest(meta: dict[str, Any]) -> str:
    """sha256 over the weights' sha256 and the sidecar's identity fields (``IDENTITY_FIELDS``)."""
    body = {"sha256": meta.get("sha256"), **{k: meta.get(k) for k in IDENTITY_FIELDS}}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def save_checkpoint(policy: ActorCriticPolicy, path: Path, meta: dict[str, Any], dtype: torch.dtype | None = None) -> Path:
    """Write the policy's weights as safetensors (in ``dtype`` if given, else as they are) and a JSON sidecar
    with provenance, checksum and the digest of its identity. Both go to temporary files first and are renamed
    into place, the sidecar last: a kill leaves either the old pair or new weights that their old sidecar calls
    corrupted (and the queue exports again), never a sidecar that vouches for weights it was not written for."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, tmp_json = path.with_name(f".{path.name}.tmp"), path.with_name(f".{path.stem}.json.tmp")
    tensors = weights(policy)
    if dtype is not None:
        tensors = {k: v.to(dtype) if v.is_floating_point() else v for k, v in tensors.items()}
    save_file(tensors, str(tmp))
    sidecar = {
        **meta,
        "weights_dtype": str(next(v.dtype for v in tensors.values() if v.is_floating_point())).removeprefix("torch."),
        "n_actions": int(policy.action_space.n),
        "package_versions": package_versions(),
        "git_commit": git_commit(),
        "sha256": sha256(tmp),
    }
    sidecar["digest"] = identity_digest(sidecar)
    tmp_json.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    tmp_json.replace(path.with_suffix(".json"))
    return path


def read_sidecar(path: Path) -> dict[str, Any]:
    """The JSON sidecar of a checkpoint (not verified: ``verify_checkpoint`` does that)."""
    sidecar = Path(path).with_suffix(".json")
    try:
        return json.loads(sidecar.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} has no sidecar {sidecar.name}: restore it with "
                              f"`git checkout -- {sidecar}`, or export the agent again") from None
    except json.JSONDecodeError as err:
        raise CheckpointError(f"sidecar {sidecar} is not valid JSON ({err}): restore it with `git checkout -- {sidecar}`") from None


def verify_checkpoint(path: Path, train_cmd: str = "") -> dict[str, Any]:
    """A checkpoint's sidecar once the pair is verified: both files there, the weights' sha256 as the sidecar
    says, and the sidecar's identity as its digest says; else ``CheckpointError`` naming the fix."""
    path = Path(path)
    hint = f"; train it with: {train_cmd}" if train_cmd else ""
    fix = f"; restore it with `git checkout -- {path.parent}` or export it again{hint}"
    if not path.exists() and not path.with_suffix(".json").exists():
        raise CheckpointError(f"checkpoint {path} (or its .json sidecar) is missing{hint}")
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} is missing beside its sidecar{fix}")
    meta = read_sidecar(path)
    if sha256(path) != meta.get("sha256"):
        raise CheckpointError(f"checkpoint {path} is corrupted: its sha256 does not match the sidecar{fix}")
    if meta.get("digest") != identity_digest(meta):
        what = "has no digest (sealed before identities were)" if "digest" not in meta else \
            "was edited: its identity (architecture, BAM form, game, actions, budget) does not match its digest"
        raise CheckpointError(f"sidecar of {path} {what}{fix}")
    return meta


def seal_sidecars(root: Path) -> list[Path]:
    """Give each sidecar under ``root`` whose weights match its sha256 the digest of its identity (checkpoints
    exported before digests existed); returns the ones it sealed."""
    sealed = []
    for path in sorted(Path(root).glob("*/*.safetensors")):
        meta = read_sidecar(path)
        if "digest" not in meta and sha256(path) == meta.get("sha256"):
            meta["digest"] = identity_digest(meta)
            path.with_suffix(".json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
            sealed.append(path)
    return sealed


def load_checkpoint(path: Path, arch: str | None = None, train_cmd: str = "") -> tuple[ActorCriticPolicy, dict[str, Any]]:
    """Load and verify a checkpoint file: checksum, identity digest, architecture, weights; returns (policy in eval
    mode, sidecar)."""
    path = Path(path)
    hint = f"; train it with: {train_cmd}" if train_cmd else ""
    meta = verify_checkpoint(path, train_cmd)
    if arch is not None and meta.get("architecture") != arch:
        raise CheckpointError(f"checkpoint {path} holds architecture {meta.get('architecture')!r}, not {arch!r}{hint}")
    policy = build_policy(meta["architecture"], meta["n_actions"], meta.get("bam_form", "sum"))
    try:
        missing, unexpected = policy.load_state_dict(load_file(str(path)), strict=False)
    except (RuntimeError, OSError) as err:
        raise CheckpointError(f"checkpoint {path} does not fit a {meta['architecture']} policy: {err}{hint}") from err
    if unexpected or any(not k.startswith(ALIASES) for k in missing):
        raise CheckpointError(f"checkpoint {path} does not fit a {meta['architecture']} policy: "
                              f"missing {missing}, unexpected {unexpected}{hint}")
    return policy.eval(), meta


def load_model(game: str, regime: str, root: Path = MODELS_DIR) -> tuple[ActorCriticPolicy, dict[str, Any]]:
    """Load the shipped policy of a game and regime from ``data/models``."""
    arch, _ = regime_arch(regime)
    return load_checkpoint(checkpoint_path(game, regime, root), arch, train_command(game, regime))



if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--seal"]:
        raise SystemExit("usage: python -m barrel_lib.training.checkpoints --seal  (digest the identity of every sidecar in data/models)")
    print(f"sealed {len(seal_sidecars(MODELS_DIR))} sidecars")
