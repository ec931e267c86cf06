"""Exporting a trained run: float32 policy, both evaluations, float16 checkpoint with its sidecar, learning
curve; snapshot agents of a run in progress the same way."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from barrel_lib.training.checkpoints import SHIP_WEIGHTS, round_weights, save_checkpoint, weights
from barrel_lib.method.envs import gym_env_id
from barrel_lib.method.evaluation import Games, evaluate
from barrel_lib.method.models import build_policy
from barrel_lib.training.config import TrainConfig
from barrel_lib.training.history import RunHistory, learning_curve
from barrel_lib.training.resume import discard_parked


def float32_policy(model: PPO, arch: str, bam_form: str = "sum"):
    """A float32 copy of a model's policy in eval mode: what is exported and evaluated."""
    policy = build_policy(arch, int(model.action_space.n), bam_form)
    policy.load_state_dict(weights(model.policy), strict=False)
    return policy.eval()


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
        "hyperparameters": cfg.hyperparameters,
        "precision": model.policy.features_extractor.precision,
        **({"bam_form": cfg.bam_form} if cfg.arch == "bam" else {}),
        **cfg.env,
        "training": {**history.summary(), "segments": history.segments},
        "command": cfg.command(),
        "evaluation": evaluate(policy, games),
        "evaluation_argmax": evaluate(policy, games, deterministic=True),
    }


def add_argmax_evaluation(cfg: TrainConfig) -> dict[str, Any]:
    """Give a shipped checkpoint exported before both evaluations were recorded its argmax one (same seed)."""
    from barrel_lib.training.checkpoints import load_checkpoint

    policy, meta = load_checkpoint(cfg.checkpoint, cfg.arch)
    if "evaluation_argmax" not in meta:
        meta["evaluation_argmax"] = evaluate(policy, Games.from_record(cfg.game, meta["evaluation"]), deterministic=True)
        sidecar = cfg.checkpoint.with_suffix(".json")
        sidecar.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return meta["evaluation_argmax"]
