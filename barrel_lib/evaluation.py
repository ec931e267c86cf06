"""Play whole games with a policy (optionally attacked, optionally recovered) and report raw scores."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
from numpy.typing import ArrayLike
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.attacks import pgd_policy
from barrel_lib.envs import Backend, make_vec_env
from barrel_lib.models import obs_logits
from barrel_lib.recovery import recover

ActFn = Callable[[torch.Tensor], np.ndarray]


def policy_actions(
    policy: ActorCriticPolicy,
    deterministic: bool = False,
    epsilon: float | None = None,
    recovery: str | None = None,
    generator: torch.Generator | None = None,
) -> ActFn:
    """Actions for uint8 observations, sampled from the policy or argmax if ``deterministic``.

    The observations are attacked with PGD at ``epsilon`` (label: the clean argmax action) and the
    decision is recovered with Algorithm 1 if asked.
    """

    def act(obs: torch.Tensor) -> np.ndarray:
        x = obs.to(policy.device).float() / 255.0
        if epsilon is not None:
            x = pgd_policy(policy, x, epsilon).adversarial
        with torch.no_grad():
            logits = recover(policy, x, recovery) if recovery else obs_logits(policy, x)
            if deterministic:
                return logits.argmax(1).cpu().numpy()
            return torch.multinomial(logits.softmax(1).cpu(), 1, generator=generator)[:, 0].numpy()

    return act


def random_actions(n_actions: int, seed: int = 0) -> ActFn:
    """Uniformly random actions: the baseline a trained policy must beat."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(0, n_actions, obs.shape[0])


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
    deterministic: bool = False,
) -> dict[str, Any]:
    """Mean, std and list of the raw scores of ``n_episodes`` whole games.

    Actions are sampled from the policy by default, as the RL Zoo evaluates Atari agents. With argmax
    actions (``deterministic=True``) the random no-op starts alone barely vary the games: a 100k-step
    MsPacman BAM-CNN-Adv. policy scored exactly 60 in each of 10 games, in both backends.
    """
    act = policy_actions(policy, deterministic, epsilon, recovery, torch.Generator().manual_seed(seed))
    scores = play(act, game, n_episodes, seed, backend=backend)
    return {"mean": float(scores.mean()), "std": float(scores.std()), "n_episodes": len(scores), "seed": seed,
            "backend": backend, "actions": "argmax" if deterministic else "sampled", "scores": scores.tolist()}


def standard_errors_apart(a: ArrayLike, b: ArrayLike) -> float:
    """|mean(a) - mean(b)| in units of the standard error of that difference (Welch)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    gap = abs(a.mean() - b.mean())
    if se == 0:
        return 0.0 if gap == 0 else float("inf")
    return float(gap / se)
