"""PPO training throughput: stock SB3 vs ours on one game, alternating in one process, against the network limit.

python -m benchmarks.train_throughput --game MsPacman --steps 8192 --rounds 2 [--adv] [--stock-buffer]
"""

from __future__ import annotations

import argparse
import time

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecFrameStack

from barrel_lib.method.envs import gym_env_id
from barrel_lib.core.precision import choose_precision, cpu_name
from barrel_lib.training.ppo import N_ENVS, PPO_HYPERPARAMS, make_ppo, make_train_env


def stock_env(game: str, seed: int) -> VecFrameStack:
    """Stock SB3's Atari training env: make_atari_env (its wrappers: no-op starts, skip 4, life loss, FIRE,
    clipping) + VecFrameStack, 8 envs."""
    return VecFrameStack(make_atari_env(gym_env_id(game), n_envs=N_ENVS, seed=seed), n_stack=4)


def stock_model(game: str, seed: int) -> PPO:
    """Stock SB3: CnnPolicy on ``stock_env`` with the same hyperparameters and schedules
    (learning rate and clip range annealed linearly to zero over each ``learn`` call, as ours)."""
    env = stock_env(game, seed)
    hp = dict(PPO_HYPERPARAMS)
    hp["learning_rate"] = LinearSchedule(hp["learning_rate"], 0.0, 1.0)
    hp["clip_range"] = LinearSchedule(hp["clip_range"], 0.0, 1.0)
    return PPO("CnnPolicy", env, seed=seed, device="cpu", **hp)


def steps_per_second(model: PPO, steps: int) -> float:
    """Env steps per second of ``model.learn`` over ``steps`` more steps."""
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def network_limit(model: PPO, repeats: int = 20) -> float:
    """Steps/s the network alone allows: one forward per env step plus n_epochs forward+backward per step."""
    policy = model.policy
    obs8 = torch.randint(0, 256, (N_ENVS, 4, 84, 84), dtype=torch.uint8).float()
    obs256 = torch.randint(0, 256, (PPO_HYPERPARAMS["batch_size"], 4, 84, 84), dtype=torch.uint8).float()
    actions = torch.zeros(PPO_HYPERPARAMS["batch_size"], dtype=torch.long)

    def timed(fn, n: int) -> float:
        fn()
        start = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - start) / n

    def forward() -> None:
        with torch.no_grad():
            policy(obs8)

    def forward_backward() -> None:
        values, log_prob, entropy = policy.evaluate_actions(obs256, actions)
        (values.sum() + log_prob.sum() + entropy.sum()).backward()

    per_step = timed(forward, 5 * repeats) / N_ENVS + PPO_HYPERPARAMS["n_epochs"] * timed(forward_backward, repeats) / len(obs256)
    return 1.0 / per_step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--game", default="MsPacman")
    parser.add_argument("--arch", default="nature")
    parser.add_argument("--steps", type=int, default=8192)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--adv", action="store_true", help="also time the adversarial regime")
    parser.add_argument("--stock-buffer", action="store_true",
                        help="also time ours with SB3's own rollout buffer (what the channels-last buffer buys)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    precision, why = choose_precision("auto", require_parity=False)  # the speed bf16 would give, learning aside
    print(f"machine: {cpu_name()}; precision chosen for ours: {precision} ({why})", flush=True)
    stock = stock_model(args.game, 0)
    ours = make_ppo(make_train_env(args.game, 0, False), args.arch, 0, device="cpu", precision=precision)
    models = {"stock": stock, "ours": ours}
    if precision != "float32":  # the same loop in float32, for the precision's own ratio in this run
        models["ours_float32"] = make_ppo(make_train_env(args.game, 0, False), args.arch, 0, device="cpu", precision="float32")
    if args.stock_buffer:
        models["ours_sb3_buffer"] = make_ppo(make_train_env(args.game, 0, False), args.arch, 0, device="cpu",
                                             precision=precision, rollout_buffer_class=RolloutBuffer)
    if args.adv:
        models["ours_adv"] = make_ppo(make_train_env(args.game, 0, True), args.arch, 0, device="cpu", precision=precision)
    for model in models.values():
        model.learn(PPO_HYPERPARAMS["n_steps"] * N_ENVS)  # warm-up: one rollout and update
    rates: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.rounds):
        for name, model in models.items():
            rates[name].append(steps_per_second(model, args.steps))
            print(f"{name}: {rates[name][-1]:.0f} steps/s", flush=True)
    limit = network_limit(ours)
    best = {name: max(r) for name, r in rates.items()}
    for name, rate in best.items():
        print(f"{name} (best of {args.rounds}): {rate:.0f} steps/s")
    print(f"limit (network alone, {args.arch}, {precision} channels-last): {limit:.0f} steps/s")
    print(f"ratio vs stock: {best['ours'] / best['stock']:.2f}")
    print(f"fraction of limit: {best['ours'] / limit:.2f}")
    if "ours_float32" in best:
        print(f"{precision} vs float32 (ours): {best['ours'] / best['ours_float32']:.2f}")
    if "ours_sb3_buffer" in best:
        print(f"channels-last buffer vs SB3's (ours): {best['ours'] / best['ours_sb3_buffer']:.2f}")
    if args.adv:
        print(f"adversarial cost: {best['ours'] / best['ours_adv']:.2f}x slower than plain")


if __name__ == "__main__":
    main()
