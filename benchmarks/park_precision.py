"""What storing a park's weights in float16 (or bfloat16) does to the policy, against what training does.

python -m benchmarks.park_precision --game SpaceInvaders --arch bam --adv
Loads the cell's resume point (the run folder's ``latest.safetensors``), rounds its policy's weights to float16 and
to bfloat16, and compares each rounded policy with the float32 one on 512 states of random play: mean
KL(float32 || rounded), the share of states whose argmax action is unchanged and the largest weight change.
Beside it, the same comparison with the cell's parked copy (``data/partial/...``, an earlier step of the
same run) says how far the training in between moved the policy: the yardstick for "negligible". It also
prints the sizes of the full resume point, of it without Adam's state and of the compact park
(``training.compact_resume_point``). Reads files only; it does not train (a few seconds, one thread).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import pandas as pd
import torch

from benchmarks.resume_fidelity import probe_states
from barrel_lib.method.models import obs_logits
from barrel_lib.core.precision import cpu_name
from barrel_lib.analysis.results import RESULTS_DIR, write_table
from barrel_lib.training.config import RESUME_FILE
from barrel_lib.training.resume import PARK_WEIGHTS, compact_resume_point, load_resume_point
from barrel_lib.training.config import TrainConfig
from barrel_lib.training.ppo import make_train_env


def log_probs(policy, states: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return torch.log_softmax(obs_logits(policy, states), 1)


def compare(p: torch.Tensor, q: torch.Tensor) -> dict[str, float]:
    """KL(p || q) averaged over states, and the share of states whose argmax agrees."""
    return {"kl": float((p.exp() * (p - q)).sum(1).mean()), "argmax_same": float((p.argmax(1) == q.argmax(1)).float().mean())}


def rounded(policy, dtype: torch.dtype) -> tuple[dict[str, torch.Tensor], float]:
    """The policy's state dict rounded to ``dtype`` and back, and the largest absolute change."""
    sd = policy.state_dict()
    out = {k: v.to(dtype).to(v.dtype) if v.is_floating_point() else v for k, v in sd.items()}
    return out, max(float((out[k] - v).abs().max()) for k, v in sd.items() if v.is_floating_point())


def zip_sizes(zip_path: Path) -> dict[str, int]:
    """Bytes of the full resume point, of it without Adam's state (float32 weights) and of the compact park."""
    sizes = {"full": zip_path.stat().st_size}
    with tempfile.TemporaryDirectory() as tmp:
        for name, weights in (("no_moments", None), ("compact", PARK_WEIGHTS)):
            copy = Path(tmp) / f"{name}{zip_path.suffix}"
            shutil.copy2(zip_path, copy)
            compact_resume_point(copy, weights)
            sizes[name] = copy.stat().st_size
    return sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--game", default="SpaceInvaders")
    parser.add_argument("--arch", default="bam", choices=["nature", "bam"])
    parser.add_argument("--adv", action="store_true")
    parser.add_argument("--states", type=int, default=512)
    parser.add_argument("--results-dir", default=str(RESULTS_DIR))
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = TrainConfig(args.game, args.arch, args.adv)
    latest = cfg.run_dir / RESUME_FILE
    if not latest.exists():
        raise SystemExit(f"park_precision: {latest} does not exist: train the cell first ({cfg.command()})")
    model = load_resume_point(cfg, make_train_env(cfg.game, cfg.seed, cfg.adversarial))
    states = probe_states(args.game, args.states, 0)
    p = log_probs(model.policy, states)
    original = {k: v.clone() for k, v in model.policy.state_dict().items()}
    rows = []
    for name, dtype in (("float16", torch.float16), ("bfloat16", torch.bfloat16)):
        sd, max_change = rounded(model.policy, dtype)
        model.policy.load_state_dict(sd)
        rows.append({"against": f"{name} rounding", "steps_apart": 0, **compare(p, log_probs(model.policy, states)),
                     "max_weight_change": max_change})
        model.policy.load_state_dict(original)
    parked = cfg.parked / RESUME_FILE
    if parked.exists():
        earlier = load_resume_point(cfg, make_train_env(cfg.game, cfg.seed, cfg.adversarial), cfg.parked)
        change = max(float((earlier.policy.state_dict()[k].float() - v).abs().max()) for k, v in original.items() if v.is_floating_point())
        rows.append({"against": f"the park at {earlier.num_timesteps:,}", "steps_apart": model.num_timesteps - earlier.num_timesteps,
                     **compare(p, log_probs(earlier.policy, states)), "max_weight_change": change})
    sizes = zip_sizes(latest)
    df = pd.DataFrame(rows)
    out = write_table(df, "park_precision", dict(cell=f"{cfg.game}/{cfg.name}", timesteps=model.num_timesteps,
                                                  states=args.states, zip_bytes=sizes), {}, results_dir=args.results_dir)
    print(f"machine: {cpu_name()}; {cfg.game} {cfg.name} at {model.num_timesteps:,} steps, {args.states} states of random play")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print("zip bytes: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sizes.items()))
    print(f"written: {out}")


if __name__ == "__main__":
    main()
