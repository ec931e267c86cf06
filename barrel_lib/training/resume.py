"""A run's resume point (weights and Adam's state as safetensors, no pickle), resuming in the right precision,
and parking: a compact copy committed under ``data/partial`` so a fresh machine can go on."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

from barrel_lib.training.checkpoints import weights
from barrel_lib.core.precision import cpu_has_bf16
from barrel_lib.core.provenance import cpu_name
from barrel_lib.training.config import (DELTA_FILE, OLD_RESUME_FILE, PARKED_FILES, RESUME_FILE, WEIGHTS_DELTA, WEIGHTS_FROM,
                                        WEIGHTS_SHA256, TrainConfig)
from barrel_lib.training.history import RunHistory
from barrel_lib.training.ppo import ChannelsLastRolloutBuffer, make_ppo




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


def load_resume_point(cfg: TrainConfig, env: VecEnv, run_dir: Path | None = None) -> PPO:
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


def park(run_dir: Path, parked_dir: Path, compact: bool = True, tries: int = 3, base: Path | None = None) -> Path:
    """Copy a run's resume point and game log to ``parked_dir`` (committed, so a fresh machine can resume);
    ``compact`` (the default) drops Adam's state from the copy and stores its weights in float16
    (``compact_resume_point``). With ``base``, a committed snapshot agent of the same run
    (``TrainConfig.park_base``), a compact park stores those float16 weights as their differences from the
    snapshot's instead (``park_by_delta``): the same weights, bit for bit, in a file git compresses.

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
    (parked_dir / DELTA_FILE).unlink(missing_ok=True)  # an earlier park's differences, not this one's
    if compact:
        compact_resume_point(parked_dir / RESUME_FILE)
        if base is not None:
            park_by_delta(parked_dir, base)
    (parked_dir / OLD_RESUME_FILE).unlink(missing_ok=True)  # a park converted from a zip keeps no zip
    return parked_dir


def _wrap16(x: torch.Tensor) -> torch.Tensor:
    """Integers taken modulo 2**16 into int16's range: the sum or difference of two 16-bit patterns, exactly."""
    return ((x.to(torch.int32) + 32768) % 65536 - 32768).to(torch.int16)


def _file_sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def park_by_delta(parked_dir: Path, snapshot: Path) -> bool:
    """Rewrite a compact park's float16 weights as each weight's 16 bits minus the snapshot agent's, modulo 2**16
    (``DELTA_FILE``; ``latest.json`` names the snapshot and its sha256), and drop ``latest.safetensors``; ``unpark``
    adds them back. The differences are exact; where the run has moved little since the snapshot they are small
    numbers, which git's compression shrinks. Left a plain compact park (False) where the snapshot does not hold
    the same tensors in float16; refused if the differences do not give the weights back, bit for bit."""
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    path, snapshot = parked_dir / RESUME_FILE, Path(snapshot)
    ours, theirs = load_file(str(path)), load_file(str(snapshot))
    with safe_open(str(path), "pt") as f:
        metadata = f.metadata()
    if any(k.removeprefix("policy/") not in theirs or theirs[k.removeprefix("policy/")].shape != v.shape
           or v.dtype != torch.float16 or theirs[k.removeprefix("policy/")].dtype != torch.float16 for k, v in ours.items()):
        return False
    delta = {k: _wrap16(v.view(torch.int16).to(torch.int32) - theirs[k.removeprefix("policy/")].view(torch.int16))
             for k, v in ours.items()}
    if any(not torch.equal(add_delta(theirs, {k: d})[k], ours[k]) for k, d in delta.items()):
        raise ValueError(f"park by delta: the differences from {snapshot.name} do not give {path}'s weights back")
    tmp = parked_dir / f".{DELTA_FILE}.tmp"
    save_file(delta, str(tmp), metadata=metadata)
    tmp.replace(parked_dir / DELTA_FILE)
    marker = json.loads((parked_dir / "latest.json").read_text())
    marker.update({WEIGHTS_FROM: os.path.relpath(snapshot, parked_dir), WEIGHTS_DELTA: DELTA_FILE,
                   WEIGHTS_SHA256: _file_sha256(snapshot)})
    (parked_dir / "latest.json").write_text(json.dumps(marker) + "\n")
    path.unlink()
    return True


def add_delta(snapshot: dict[str, torch.Tensor], delta: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The float16 weights ``park_by_delta`` encoded: the snapshot's (names without ``policy/``) plus each
    difference (``policy/<name>``), modulo 2**16."""
    return {k: _wrap16(snapshot[k.removeprefix("policy/")].view(torch.int16).to(torch.int32) + d.to(torch.int32)).view(torch.float16)
            for k, d in delta.items()}


def park_at_snapshot(resume_dir: Path, parked_dir: Path, snapshot: Path) -> Path:
    """Park a resume point taken at a snapshot's step by delta from that snapshot (``park``, ``park_by_delta``):
    the snapshot agent, committed beside it, is the same policy in float16, so the differences are all zeros and
    git gets little more than the game log and ``latest.json``. ``resume_dir``: a copy of the run folder taken
    while it stood at that step. Refused, before anything is written, unless its step is the snapshot's and its
    policy rounded to float16 is the snapshot's, tensor for tensor."""
    from safetensors.torch import load_file

    resume_dir, parked_dir, snapshot = Path(resume_dir), Path(parked_dir), Path(snapshot)
    marker = json.loads((resume_dir / "latest.json").read_text())
    steps = resume_steps(resume_dir / RESUME_FILE)
    sidecar = snapshot.with_suffix(".json")
    if not snapshot.exists() or not sidecar.exists():
        raise FileNotFoundError(f"park at a snapshot: {snapshot} (and its sidecar) is not there: export the snapshot first")
    at = json.loads(sidecar.read_text()).get("snapshot_step")
    if not steps == marker["num_timesteps"] == at:
        raise ValueError(f"park at a snapshot: {resume_dir} holds step {steps} (latest.json: {marker['num_timesteps']}), "
                         f"the snapshot {snapshot.name} step {at}: copy the run folder while it stands at the snapshot's step")
    ours = {k.removeprefix("policy/"): v.to(PARK_WEIGHTS) if v.is_floating_point() else v
            for k, v in load_file(str(resume_dir / RESUME_FILE)).items() if k.startswith("policy/")}
    theirs = load_file(str(snapshot))
    differ = sorted(set(ours) ^ set(theirs)) or [k for k in ours if not torch.equal(ours[k], theirs[k])]
    if differ:
        raise ValueError(f"park at a snapshot: the policy in {resume_dir} is not the snapshot {snapshot.name} "
                         f"(first of {len(differ)} tensors that differ: {differ[0]}): park it with --park instead")
    return park(resume_dir, parked_dir, base=snapshot)


def unpark(parked_dir: Path, run_dir: Path) -> bool:
    """Seed an empty run folder from a parked copy, if there is one; True if it did. A park by delta
    (``park_by_delta``) gets its weights from the snapshot agent it names plus its differences."""
    if (run_dir / RESUME_FILE).exists() or (run_dir / OLD_RESUME_FILE).exists() or not (parked_dir / "latest.json").exists():
        return False
    marker = json.loads((parked_dir / "latest.json").read_text())
    if (parked_dir / RESUME_FILE).exists():
        copy_resume_point(parked_dir, run_dir)
    elif WEIGHTS_FROM in marker:
        from safetensors.torch import load_file, save_file

        snapshot = parked_dir / marker.pop(WEIGHTS_FROM)
        if not snapshot.exists():
            raise FileNotFoundError(f"the park {parked_dir} takes its weights from the snapshot {snapshot}, which is not "
                                    "there: restore it (`git checkout -- data/models`) and resume again")
        digest, delta = marker.pop(WEIGHTS_SHA256, None), marker.pop(WEIGHTS_DELTA, None)
        if digest is None or delta is None:
            raise ValueError(f"the park {parked_dir} names the snapshot {snapshot} but its latest.json lacks {WEIGHTS_DELTA} "
                             f"(its differences from it) or {WEIGHTS_SHA256} (the snapshot's digest): park the run again with --park")
        if _file_sha256(snapshot) != digest:
            raise ValueError(f"the park {parked_dir} holds its weights as differences from the snapshot {snapshot}, "
                             "whose file has changed since: restore it (`git checkout -- data/models`) and resume again")
        run_dir.mkdir(parents=True, exist_ok=True)
        tensors = add_delta(load_file(str(snapshot)), load_file(str(parked_dir / delta)))
        save_file(tensors, str(run_dir / RESUME_FILE), metadata={"num_timesteps": str(marker["num_timesteps"])})
        shutil.copy2(parked_dir / "episodes.csv", run_dir / "episodes.csv")
        (run_dir / "latest.json").write_text(json.dumps(marker) + "\n")
    else:
        return False
    print(f"seeded {run_dir} from the parked run {parked_dir}", flush=True)
    return True


def discard_parked(parked_dir: Path, timesteps: int) -> None:
    """Delete a parked copy made obsolete by a run exported at ``timesteps`` (never one that got further)."""
    marker = parked_dir / "latest.json"
    if marker.exists() and json.loads(marker.read_text())["num_timesteps"] <= timesteps:
        shutil.rmtree(parked_dir)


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
