"""The paper's Atari games as SB3 vector envs with one observation layout: uint8 (n_envs, 4, 84, 84).

Default reading of the paper's ``Breakout-v4`` etc. with "a frame-skipping of 4 frames": the
``NoFrameskip-v4`` ids wrapped in SB3's Atari preprocessing (skip 4 with max-pooling), because ALE's
plain ``-v4`` ids add their own random skip of 2-4 frames on top of any wrapper. ``env_id`` overrides it.
Two backends compute the same preprocessing: ``gymnasium`` (SB3's ``make_atari_env`` stack, the
reference) and ``envpool`` (its C++ Atari, several times faster).
"""

from __future__ import annotations

from typing import Any, Literal

import ale_py
import gymnasium as gym
import numpy as np
from stable_baselines3.common.atari_wrappers import AtariWrapper
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecTransposeImage

from barrel_lib.core.registry import GAMES

gym.register_envs(ale_py)

ENVPOOL_TASKS = {"Breakout": "Breakout-v5", "MsPacman": "MsPacman-v5", "SpaceInvaders": "SpaceInvaders-v5"}
BACKENDS = ("envpool", "gymnasium")
Backend = Literal["envpool", "gymnasium"]
MAX_EPISODE_STEPS = 27_000  # agent steps (108,000 frames), the usual Atari cap; also envpool's default
NOOP_MAX = 30
FRAME_STACK = 4
# Games that wait for FIRE after a life loss: with no-op actions Breakout stands still from its first
# life loss on (3,000 steps without a change), SpaceInvaders and MsPacman play on to game over
# (tests/test_envs.py). For these the env presses no-op, FIRE and RIGHT after each life loss, as SB3's
# EpisodicLifeEnv + FireResetEnv do in training (and in the RL Zoo's evaluation, which uses the same stack).
FIRE_STALLED = ("Breakout",)
HELP_ACTIONS = (0, 1, 2)  # no-op, FIRE, RIGHT: SB3's EpisodicLifeEnv.reset, then FireResetEnv.reset


def fire_after_life_loss(game: str, requested: bool | None = None) -> bool:
    """Whether the env presses FIRE for the agent after a life loss: ``requested``, or by default for the
    games that wait for it (``FIRE_STALLED``). Only a game with a FIRE action can have it."""
    check_game(game)
    if requested is None:
        return game in FIRE_STALLED
    if requested and game == "MsPacman":
        raise ValueError("MsPacman has no FIRE action: fire_after_life_loss applies to Breakout and SpaceInvaders")
    return bool(requested)


def check_game(game: str) -> str:
    """Return ``game`` if it is one of the paper's games, else raise an error listing the valid names."""
    if game not in GAMES:
        raise ValueError(f"unknown game {game!r}; valid games: {', '.join(GAMES)}")
    return game


def gym_env_id(game: str, env_id: str | None = None) -> str:
    """The gymnasium id used for a game: the ``NoFrameskip-v4`` default or an explicit override."""
    return env_id or GAMES[check_game(game)]


def action_meanings(game: str) -> list[str]:
    """The names of a game's actions, in the order the policy's logits use (ALE's minimal action set)."""
    env = gym.make(gym_env_id(game))
    try:
        return list(env.unwrapped.get_action_meanings())
    finally:
        env.close()


def make_vec_env(
    game: str,
    n_envs: int = 8,
    seed: int = 0,
    training: bool = True,
    backend: Backend = "envpool",
    env_id: str | None = None,
    num_threads: int | None = None,
    noop_max: int = NOOP_MAX,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    fire: bool | None = None,
) -> VecEnv:
    """Vector env for a game: training adds life loss as episode end and reward clipping.

    Whole games (raw score, length) are reported in ``info["episode"]`` as SB3's Monitor does; a game cut
    at ``max_episode_steps`` agent steps has ``info["TimeLimit.truncated"]``. ``fire``: whether the env
    presses FIRE after a life loss (``fire_after_life_loss``; default: in the games that wait for it).
    The gymnasium backend is SB3's own stack: in training its FireResetEnv presses FIRE after every life
    loss of a game with a FIRE action, whatever ``fire`` says.
    """
    fire = fire_after_life_loss(game, fire)
    if max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be at least 1, got {max_episode_steps}")
    if backend == "envpool":
        if env_id is not None:
            raise ValueError("env_id overrides apply to the gymnasium backend; use backend='gymnasium'")
        return EnvpoolVecEnv(game, n_envs, seed, training, num_threads, noop_max, max_episode_steps, fire)
    if backend != "gymnasium":
        raise ValueError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    atari = {"terminal_on_life_loss": training, "clip_reward": training, "noop_max": noop_max}
    venv = sb3_make_vec_env(
        gym_env_id(game, env_id),
        n_envs=n_envs,
        seed=seed,
        env_kwargs={"max_episode_steps": max_episode_steps * 4},
        # in evaluation no life loss ends an episode, so SB3's FireResetEnv never presses FIRE after one
        wrapper_class=(lambda env: FireAfterLifeLoss(AtariWrapper(env, **atari))) if fire and not training else AtariWrapper,
        wrapper_kwargs=None if fire and not training else atari,
    )
    return VecTransposeImage(VecFrameStack(venv, n_stack=FRAME_STACK))


class FireAfterLifeLoss(gym.Wrapper):
    """Whole-game play (gymnasium backend) that presses no-op, FIRE, RIGHT after each life loss, as
    ``EnvpoolVecEnv`` does; their rewards reach the game's score (Monitor sits below) but not the agent."""

    def step(self, action: int):
        lives = self.env.unwrapped.ale.lives()
        obs, reward, terminated, truncated, info = self.env.step(action)
        if 0 < self.env.unwrapped.ale.lives() < lives and not (terminated or truncated):
            for a in HELP_ACTIONS:
                obs, _, terminated, truncated, info = self.env.step(a)
                if terminated or truncated:
                    break
        return obs, reward, terminated, truncated, info


class EnvpoolVecEnv(VecEnv):
    """SB3 ``VecEnv`` over envpool's Atari (frame skip 4, max-pool, 84x84 grey, no-op and fire reset).

    Life loss, reward clipping and frame stacking are done here, as SB3's ``EpisodicLifeEnv``,
    ``ClipRewardEnv`` and ``VecFrameStack`` do them: a life loss ends the training episode but the game
    goes on from the same frame, and every episode end restarts the stack from zeros. envpool's own
    episodic-life mode cannot be used: an explicit ``reset(ids)`` there restarts the whole game.
    With ``fire`` (``fire_after_life_loss``) each env that lost a life steps no-op, FIRE and RIGHT
    before the agent acts again, as SB3's EpisodicLifeEnv + FireResetEnv do: their rewards and steps
    count for the game's score and length, not for the agent; in training the agent's next episode starts
    from the frame after them, in evaluation they enter the frame stack.
    """

    def __init__(
        self,
        game: str,
        n_envs: int,
        seed: int,
        training: bool,
        num_threads: int | None = None,
        noop_max: int = NOOP_MAX,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        fire: bool = False,
    ) -> None:
        import envpool

        self.pool = envpool.make_gymnasium(
            ENVPOOL_TASKS[check_game(game)],
            num_envs=n_envs,
            seed=seed,
            num_threads=num_threads or min(n_envs, 2),
            episodic_life=False,
            reward_clip=False,
            noop_max=noop_max + 1,  # envpool draws in [0, noop_max]; SB3 in [1, noop_max]
            frame_skip=4,
            stack_num=1,
            img_height=84,
            img_width=84,
            gray_scale=True,
            use_fire_reset=True,
            repeat_action_probability=0.0,
            max_episode_steps=max_episode_steps,
        )
        obs_space = gym.spaces.Box(0, 255, (FRAME_STACK, 84, 84), dtype=np.uint8)
        super().__init__(n_envs, obs_space, self.pool.action_space)
        self.training, self.fire = training, fire
        self._stack = np.zeros((n_envs, FRAME_STACK, 84, 84), dtype=np.uint8)
        self._lives = np.zeros(n_envs, dtype=np.int64)
        self._score = np.zeros(n_envs, dtype=np.float64)
        self._length = np.zeros(n_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        frames, info = self.pool.reset()
        self._lives[:] = info["lives"]
        self._score[:] = 0
        self._length[:] = 0
        self._stack[:] = 0
        self._stack[:, -1] = frames[:, 0]
        return self._stack.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def _push(self, ids: np.ndarray, frames: np.ndarray) -> None:
        """Shift the frame stacks of envs ``ids`` by one and put ``frames`` (n, 1, 84, 84) last."""
        self._stack[ids, :-1] = self._stack[ids, 1:]
        self._stack[ids, -1] = frames[:, 0]

    def _press_fire(self, ids: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """No-op, FIRE, RIGHT for envs ``ids`` (they lost a life); ``frames`` gets their last frame.
        Returns, per env, whether its game ended meanwhile and whether the step cap cut it."""
        over, cut = np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool)
        for action in HELP_ACTIONS:
            ids = ids[~over[ids]]
            if not len(ids):
                break
            f, reward, terminated, truncated, info = self.pool.step(np.full(len(ids), action), ids.astype(np.int32))
            ids = np.asarray(info["env_id"])
            self._score[ids] += reward
            self._length[ids] += 1
            self._lives[ids] = info["lives"]
            frames[ids] = f
            if not self.training:
                self._push(ids, f)
            over[ids], cut[ids] = terminated | truncated, truncated & ~terminated
        return over, cut

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        frames, reward, terminated, truncated, info = self.pool.step(self._actions)
        game_over = terminated | truncated
        cut = truncated & ~terminated
        life_lost = (info["lives"] < self._lives) & ~game_over
        self._lives[:] = info["lives"]
        self._score += reward
        self._length += 1
        done = game_over | (life_lost & self.training)
        self._push(np.arange(self.num_envs), frames)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = self._stack[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(cut[i])
        if self.fire and life_lost.any():
            over, cut_in_help = self._press_fire(np.flatnonzero(life_lost), frames)
            for i in np.flatnonzero(over & ~done):  # evaluation: the game ended while the env pressed FIRE
                infos[i]["terminal_observation"] = self._stack[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(cut_in_help[i])
            game_over |= over
            done |= over
        for i in np.flatnonzero(game_over):
            infos[i]["episode"] = {"r": float(self._score[i]), "l": int(self._length[i])}
        self._score[game_over] = 0
        self._length[game_over] = 0
        if game_over.any():
            # envpool resets a finished game on the next step; do it now, as SB3 expects
            ids = np.flatnonzero(game_over).astype(np.int32)
            reset_frames, reset_info = self.pool.reset(ids)
            frames[ids] = reset_frames
            self._lives[ids] = reset_info["lives"]
        self._stack[done] = 0
        self._stack[done, -1] = frames[done, 0]
        if self.training:
            reward = np.sign(reward)
        return self._stack.copy(), reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.pool.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("envpool envs have no per-env methods")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * self.num_envs

    def seed(self, seed: int | None = None) -> list[int | None]:
        """No-op: envpool is seeded when it is made (``make_vec_env(seed=...)``)."""
        return [None] * self.num_envs
