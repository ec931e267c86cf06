"""Play whole games with a policy (optionally attacked, optionally recovered) and report raw scores."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from numpy.typing import ArrayLike
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.method.decide import Setting, decide
from barrel_lib.method.envs import BACKENDS, MAX_EPISODE_STEPS, Backend, fire_after_life_loss, make_vec_env

ActFn = Callable[[torch.Tensor], np.ndarray]
GAME_ENVS = 5  # envs that play an evaluation's games side by side (the tables use their own, tables.EVAL_ENVS)


def policy_actions(
    policy: ActorCriticPolicy,
    deterministic: bool = False,
    setting: Setting = Setting(),
    generator: torch.Generator | None = None,
    source: ActorCriticPolicy | None = None,
) -> ActFn:
    """Actions for uint8 observations under ``setting`` (``decide``; ``source``: the policy a transfer attack
    crafts on), sampled or argmax if ``deterministic``."""

    def act(obs: torch.Tensor) -> np.ndarray:
        logits = decide(policy, obs, setting, source=source).acted
        if deterministic:
            return logits.argmax(1).cpu().numpy()
        return torch.multinomial(logits.softmax(1).cpu(), 1, generator=generator)[:, 0].numpy()

    return act


def random_actions(n_actions: int, seed: int = 0) -> ActFn:
    """Uniformly random actions: the baseline a trained policy must beat."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(0, n_actions, obs.shape[0])


@dataclass(frozen=True)
class Games:
    """Which whole games an agent plays: the game, how many, the seed, the envs and the env protocol.

    Validated once, here (the game, counts, backend, whether the game can have ``fire``); ``fire``: the env
    presses FIRE after a life loss (``envs.fire_after_life_loss``; default: in the games that wait for it).
    An evaluation records all of it, so it can be replayed.
    """

    game: str
    n_episodes: int = 10
    seed: int = 0
    n_envs: int = GAME_ENVS
    backend: Backend = "envpool"
    max_steps: int = MAX_EPISODE_STEPS
    fire: bool | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "fire", fire_after_life_loss(self.game, self.fire))
        for name in ("n_episodes", "n_envs", "max_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; valid: {', '.join(BACKENDS)}")
        object.__setattr__(self, "n_envs", min(self.n_envs, self.n_episodes))

    def env(self):
        """The evaluation vector env: whole games, raw scores."""
        return make_vec_env(self.game, n_envs=self.n_envs, seed=self.seed, training=False, backend=self.backend,
                            max_episode_steps=self.max_steps, fire=self.fire)

    def record(self) -> dict[str, Any]:
        """What an evaluation stores to be replayed (``from_record`` reads it back)."""
        return {"n_episodes": self.n_episodes, "seed": self.seed, "n_envs": self.n_envs, "backend": self.backend,
                "max_steps": self.max_steps, "fire_after_life_loss": self.fire}

    @classmethod
    def from_record(cls, game: str, record: dict[str, Any]) -> "Games":
        """The games an evaluation record was played on; one made before the FIRE adapter had none
        (``fire_after_life_loss`` missing: False)."""
        return cls(game, record["n_episodes"], record["seed"], record.get("n_envs", GAME_ENVS),
                   record.get("backend", "envpool"), record.get("max_steps", MAX_EPISODE_STEPS),
                   record.get("fire_after_life_loss", False))


def play_games(act: ActFn, games: Games, record: Callable[[np.ndarray, np.ndarray], None] | None = None
               ) -> list[dict[str, Any]]:
    """``games.n_episodes`` whole games (no life-loss ends, no reward clipping): per game its raw score
    ``r``, length ``l``, whether the ``max_steps`` cap cut it (``truncated``) and its env ``env``.

    Each env plays a fixed quota of games, so short games are not over-represented. ``record(obs, game)``
    sees every observation batch the agent acts on, with the index of the game each state belongs to
    (in the order of the returned list; -1 for an env that has played its quota).
    """
    n_envs, n_episodes = games.n_envs, games.n_episodes
    quota = np.array([n_episodes // n_envs + (i < n_episodes % n_envs) for i in range(n_envs)])
    env = games.env()
    played_games: list[list[dict[str, Any]]] = [[] for _ in range(n_envs)]
    from tqdm.std import tqdm  # on stderr: the book's pages drop it, a terminal shows it

    bar = tqdm(total=n_episodes, desc=f"{games.game}: games", leave=False, disable=n_episodes < 2)
    first = np.r_[0, np.cumsum(quota)[:-1]]  # index of each env's first game in the returned list
    obs = env.reset()
    actions = np.zeros(n_envs, dtype=np.int64)
    while any(len(g) < q for g, q in zip(played_games, quota)):
        played = np.array([len(g) for g in played_games])
        active = played < quota  # an env that has played its quota idles on no-op: no forward pass, no attack
        if record is not None:
            record(obs, np.where(active, first + played, -1))
        actions[:] = 0
        actions[active] = act(torch.as_tensor(obs[active]))
        obs, _, _, infos = env.step(actions)
        for i, info in enumerate(infos):
            if "episode" in info and len(played_games[i]) < quota[i]:
                played_games[i].append({"r": float(info["episode"]["r"]), "l": int(info["episode"]["l"]), "env": i,
                                        "truncated": bool(info.get("TimeLimit.truncated", False))})
                bar.update(1)
    bar.close()
    env.close()
    return [x for g in played_games for x in g]


def play(act: ActFn, games: Games) -> np.ndarray:
    """Raw scores of whole games (``play_games`` without the details)."""
    return np.asarray([g["r"] for g in play_games(act, games)])


def evaluate(policy: ActorCriticPolicy, games: Games, setting: Setting = Setting(),
             deterministic: bool = False, source: ActorCriticPolicy | None = None) -> dict[str, Any]:
    """Mean, std and list of the raw scores of ``games``, with what replays them (``Games.record``).

    Actions are sampled from the policy by default, as the RL Zoo evaluates Atari agents. With argmax
    actions (``deterministic=True``) the random no-op starts alone barely vary the games: a 100k-step
    MsPacman BAM-CNN-Adv. policy scored exactly 60 in each of 10 games, in both backends. ``source``: the
    policy of ``setting.source``, for a transfer attack.
    """
    act = policy_actions(policy, deterministic, setting, torch.Generator().manual_seed(games.seed), source)
    played = play_games(act, games)
    scores = np.asarray([g["r"] for g in played])
    out = {"mean": float(scores.mean()), "std": float(scores.std()), **games.record(),
           "actions": "argmax" if deterministic else "sampled", "scores": scores.tolist()}
    out["n_episodes"] = len(scores)
    if setting != Setting():
        out["setting"] = setting.slug
    out.update(lengths=[g["l"] for g in played], truncated=sum(g["truncated"] for g in played))
    return out


def standard_errors_apart(a: ArrayLike, b: ArrayLike) -> float:
    """|mean(a) - mean(b)| in units of the standard error of that difference (Welch)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    gap = abs(a.mean() - b.mean())
    if se == 0:
        return 0.0 if gap == 0 else float("inf")
    return float(gap / se)
