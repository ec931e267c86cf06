"""The PPO pieces of training: the RL Zoo's Atari hyperparameters, the adversarial observation wrapper (PGD
every ``ADV_PERIOD``-th step), the channels-last rollout buffer and the SB3 PPO factory."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from barrel_lib.method.attacks import pgd_policy
from barrel_lib.method.envs import Backend, make_vec_env
from barrel_lib.method.models import policy_kwargs


N_ENVS = 8

PPO_HYPERPARAMS: dict[str, Any] = {  # RL Zoo's atari entry for PPO
    "n_steps": 128,
    "n_epochs": 4,
    "batch_size": 256,
    "learning_rate": 2.5e-4,
    "clip_range": 0.1,
    "vf_coef": 0.5,
    "ent_coef": 0.01,
}

ADV_PERIOD, ADV_EPSILON, ADV_STEPS = 10, 0.1, 40


class AdversarialObservations(VecEnvWrapper):
    """Every ``period``-th observation batch the agent sees is replaced by PGD examples against its policy.

    The label is the policy's current argmax action. Attacked batches come back as float32 in [0, 255].
    Set ``policy`` before stepping.
    """

    def __init__(self, venv: VecEnv, period: int = ADV_PERIOD, epsilon: float = ADV_EPSILON, steps: int = ADV_STEPS) -> None:
        super().__init__(venv)
        self.period, self.epsilon, self.steps = period, epsilon, steps
        self.policy: torch.nn.Module | None = None
        self.count = 0
        self.attacked_steps: list[int] = []

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        """Count the observation batch and perturb it if it is a ``period``-th one."""
        self.count += 1
        if self.count % self.period:
            return obs
        if self.policy is None:
            raise RuntimeError("AdversarialObservations.policy must be set before stepping")
        self.attacked_steps.append(self.count)
        x = torch.as_tensor(obs, device=self.policy.device).float() / 255.0
        adv = pgd_policy(self.policy, x, self.epsilon, self.steps).adversarial
        return (adv * 255.0).cpu().numpy()

    def reset(self) -> np.ndarray:
        return self._observe(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        return self._observe(obs), rewards, dones, infos


def make_train_env(game: str, seed: int, adversarial: bool, backend: Backend = "envpool", fire: bool | None = None,
                   **adv: Any) -> VecEnv:
    """The training vector env of a regime: 8 envs, life loss and clipping, PGD every 10th step if adversarial;
    ``fire``: FIRE pressed after a life loss (default: in the games that wait for it, ``envs.FIRE_STALLED``)."""
    env = make_vec_env(game, n_envs=N_ENVS, seed=seed, training=True, backend=backend, fire=fire)
    return AdversarialObservations(env, **adv) if adversarial else env


class ChannelsLastRolloutBuffer(RolloutBuffer):
    """SB3's ``RolloutBuffer`` keeping image observations channels-last, (H, W, C) per state, in the dtype SB3
    keeps them in (the observation space's: uint8), and handing them to the policy as (N, C, H, W) views with
    channels-last strides. SB3's ``obs.float() / 255`` keeps that layout, so conv1 gets its input without the
    copy ``NatureCNN.conv1_activations`` makes otherwise: the same values in the same strides, so an update is
    bitwise the stock buffer's (``tests/test_training.py``); ``benchmarks.train_throughput --stock-buffer`` times both.
    As in the stock buffer, an attacked observation (float32 in [0, 255]) is stored as its floor in uint8
    (``benchmarks.adv_buffer_rounding`` measures what that changes)."""

    def reset(self) -> None:
        super().reset()
        if len(self.obs_shape) != 3:
            raise ValueError(f"ChannelsLastRolloutBuffer takes image observations (C, H, W), not {self.obs_shape}")
        c, h, w = self.obs_shape
        self.observations = np.zeros((self.buffer_size, self.n_envs, h, w, c), dtype=self.observations.dtype)

    def add(self, obs: np.ndarray, *args: Any, **kwargs: Any) -> None:
        super().add(np.moveaxis(obs, 1, -1), *args, **kwargs)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None):
        samples = super()._get_samples(batch_inds, env)
        return samples._replace(observations=samples.observations.permute(0, 3, 1, 2))


def make_ppo(env: VecEnv, arch: str, seed: int, device: str = "auto", tensorboard_log: str | None = None,
             precision: str = "float32", bam_form: str = "sum",
             rollout_buffer_class: type[RolloutBuffer] = ChannelsLastRolloutBuffer) -> PPO:
    """SB3 PPO with the RL Zoo Atari hyperparameters (linear decay of lr and clip range) and our CNN;
    ``rollout_buffer_class=RolloutBuffer``: SB3's own buffer (only to compare)."""
    hp = dict(PPO_HYPERPARAMS)
    hp["learning_rate"] = LinearSchedule(hp["learning_rate"], 0.0, 1.0)
    hp["clip_range"] = LinearSchedule(hp["clip_range"], 0.0, 1.0)
    model = PPO("CnnPolicy", env, seed=seed, device=device, tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs(arch, precision, bam_form), rollout_buffer_class=rollout_buffer_class, **hp)
    if isinstance(env, AdversarialObservations):
        env.policy = model.policy
    return model
