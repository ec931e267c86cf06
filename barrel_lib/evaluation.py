"""Play whole games with a policy (optionally attacked, optionally recovered) and report raw scores."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
from numpy.typing import ArrayLike
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.decide import Setting, decide
from barrel_lib.envs import MAX_EPISODE_STEPS, Backend, fire_after_life_loss, make_vec_env

ActFn = Callable[[torch.Tensor], np.ndarray]


def policy_actions(
    policy: ActorCriticPolicy,
    deterministic: bool = False,
    setting: Setting = Setting(),
    generator: torch.Generator | None = None,
) -> ActFn:
    """Actions for uint8 observations under ``setting`` (``decide``), sampled or argmax if ``deterministic``."""

    def act(obs: torch.Tensor) -> np.ndarray:
        logits = decide(policy, obs, setting).acted
        if deterministic:
            return logits.argmax(1).cpu().numpy()
        return torch.multinomial(logits.softmax(1).cpu(), 1, generator=generator)[:, 0].numpy()

    return act


def random_actions(n_actions: int, seed: int = 0) -> ActFn:
    """Uniformly random actions: the baseline a trained policy must beat."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(0, n_actions, obs.shape[0])


def play_games(act: ActFn, game: str, n_episodes: int = 10, seed: int = 0, n_envs: int = 5,
               backend: Backend = "envpool", max_steps: int = MAX_EPISODE_STEPS,
               record: Callable[[np.ndarray, np.ndarray], None] | None = None,
               fire: bool | None = None) -> list[dict[str, Any]]:
    """``n_episodes`` whole games (no life-loss ends, no reward clipping): per game its raw score ``r``,
    length ``l``, whether the ``max_steps`` cap cut it (``truncated``) and its env ``env``. ``fire``: the
    env presses FIRE after a life loss (``envs.fire_after_life_loss``; default: in Breakout).

    Each env plays a fixed quota of games, so short games are not over-represented. ``record(obs, game)``
    sees every observation batch the agent acts on, with the index of the game each state belongs to
    (in the order of the returned list; -1 for an env that has played its quota).
    """
    n_envs = min(n_envs, n_episodes)
    quota = np.array([n_episodes // n_envs + (i < n_episodes % n_envs) for i in range(n_envs)])
    env = make_vec_env(game, n_envs=n_envs, seed=seed, training=False, backend=backend, max_episode_steps=max_steps,
                       fire=fire)
    games: list[list[dict[str, Any]]] = [[] for _ in range(n_envs)]
    from tqdm.std import tqdm  # on stderr: the book's pages drop it, a terminal shows it

    bar = tqdm(total=n_episodes, desc=f"{game}: games", leave=False, disable=n_episodes < 2)
    first = np.r_[0, np.cumsum(quota)[:-1]]  # index of each env's first game in the returned list
    obs = env.reset()
    actions = np.zeros(n_envs, dtype=np.int64)
    while any(len(g) < q for g, q in zip(games, quota)):
        played = np.array([len(g) for g in games])
        active = played < quota  # an env that has played its quota idles on no-op: no forward pass, no attack
        if record is not None:
            record(obs, np.where(active, first + played, -1))
        actions[:] = 0
        actions[active] = act(torch.as_tensor(obs[active]))
        obs, _, _, infos = env.step(actions)
        for i, info in enumerate(infos):
            if "episode" in info and len(games[i]) < quota[i]:
                games[i].append({"r": float(info["episode"]["r"]), "l": int(info["episode"]["l"]), "env": i,
                                 "truncated": bool(info.get("TimeLimit.truncated", False))})
                bar.update(1)
    bar.close()
    env.close()
    return [x for g in games for x in g]


def play(act: ActFn, game: str, n_episodes: int = 10, seed: int = 0, n_envs: int = 5, backend: Backend = "envpool",
         max_steps: int = MAX_EPISODE_STEPS, fire: bool | None = None) -> np.ndarray:
    """Raw scores of ``n_episodes`` whole games (``play_games`` without the details)."""
    return np.asarray([g["r"] for g in play_games(act, game, n_episodes, seed, n_envs, backend, max_steps, fire=fire)])


def evaluate(
    policy: ActorCriticPolicy,
    game: str,
    n_episodes: int = 10,
    seed: int = 0,
    setting: Setting = Setting(),
    backend: Backend = "envpool",
    deterministic: bool = False,
    n_envs: int = 5,
    max_steps: int = MAX_EPISODE_STEPS,
    fire: bool | None = None,
) -> dict[str, Any]:
    """Mean, std and list of the raw scores of ``n_episodes`` whole games (``fire`` as in ``play_games``,
    recorded: an evaluation replays only in the env it was made in).

    Actions are sampled from the policy by default, as the RL Zoo evaluates Atari agents. With argmax
    actions (``deterministic=True``) the random no-op starts alone barely vary the games: a 100k-step
    MsPacman BAM-CNN-Adv. policy scored exactly 60 in each of 10 games, in both backends.
    """
    act = policy_actions(policy, deterministic, setting, torch.Generator().manual_seed(seed))
    games = play_games(act, game, n_episodes, seed, n_envs, backend, max_steps, fire=fire)
    scores = np.asarray([g["r"] for g in games])
    out = {"mean": float(scores.mean()), "std": float(scores.std()), "n_episodes": len(scores), "seed": seed,
           "backend": backend, "actions": "argmax" if deterministic else "sampled", "scores": scores.tolist(),
           "fire_after_life_loss": fire_after_life_loss(game, fire)}
    if setting != Setting():
        out["setting"] = setting.slug
    out.update(lengths=[g["l"] for g in games], max_steps=max_steps, truncated=sum(g["truncated"] for g in games))
    return out


def standard_errors_apart(a: ArrayLike, b: ArrayLike) -> float:
    """|mean(a) - mean(b)| in units of the standard error of that difference (Welch)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    gap = abs(a.mean() - b.mean())
    if se == 0:
        return 0.0 if gap == 0 else float("inf")
    return float(gap / se)
