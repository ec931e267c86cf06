"""Play whole games with a policy (optionally attacked, optionally recovered) and report raw scores."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.attacks import pgd_policy
from barrel_lib.envs import Backend, make_vec_env
from barrel_lib.models import obs_logits
from barrel_lib.recovery import recover

ActFn = Callable[[torch.Tensor], np.ndarray]


def greedy_actions(policy: ActorCriticPolicy, epsilon: float | None = None, recovery: str | None = None) -> ActFn:
    """Argmax actions for uint8 observations; attacked with PGD at ``epsilon`` and recovered if asked."""

    def act(obs: torch.Tensor) -> np.ndarray:
        x = obs.to(policy.device).float() / 255.0
        if epsilon is not None:
            x = pgd_policy(policy, x, epsilon).adversarial
        with torch.no_grad():
            logits = recover(policy, x, recovery) if recovery else obs_logits(policy, x)
        return logits.argmax(1).cpu().numpy()

    return act


def play(act: ActFn, game: str, n_episodes: int = 10, seed: int = 0, n_envs: int = 5, backend: Backend = "envpool") -> np.ndarray:
    """Raw scores of ``n_episodes`` whole games (no life-loss ends, no reward clipping).

    Each env plays a fixed quota of games, so short games are not over-represented.
    """
    n_envs = min(n_envs, n_episodes)
    quota = np.array([n_episodes // n_envs + (i < n_episodes % n_envs) for i in range(n_envs)])
    env = make_vec_env(game, n_envs=n_envs, seed=seed, training=False, backend=backend)
    scores: list[list[float]] = [[] for _ in range(n_envs)]
    obs = env.reset()
    while any(len(s) < q for s, q in zip(scores, quota)):
        obs, _, _, infos = env.step(act(torch.as_tensor(obs)))
        for i, info in enumerate(infos):
            if "episode" in info and len(scores[i]) < quota[i]:
                scores[i].append(info["episode"]["r"])
    env.close()
    return np.asarray([x for s in scores for x in s])


def evaluate(
    policy: ActorCriticPolicy,
    game: str,
    n_episodes: int = 10,
    seed: int = 0,
    epsilon: float | None = None,
    recovery: str | None = None,
    backend: Backend = "envpool",
) -> dict[str, float]:
    """Mean and std of the raw score over ``n_episodes`` whole games with greedy (argmax) actions."""
    scores = play(greedy_actions(policy, epsilon, recovery), game, n_episodes, seed, backend=backend)
    return {"mean": float(scores.mean()), "std": float(scores.std()), "n_episodes": len(scores)}
