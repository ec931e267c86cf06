import pytest
import numpy as np
import torch

from barrel_lib.method.decide import Setting
from barrel_lib.method.evaluation import Games, evaluate, play, policy_actions, random_actions, standard_errors_apart
from barrel_lib.method.models import obs_logits


def test_play_gives_each_env_its_quota_of_whole_games():
    calls = []

    def act(obs: torch.Tensor) -> np.ndarray:
        calls.append(obs.shape)
        return np.random.default_rng(len(calls)).integers(0, 9, obs.shape[0])

    scores = play(act, Games("MsPacman", n_episodes=3, n_envs=2))
    assert len(scores) == 3 and calls[0] == (2, 4, 84, 84)
    assert calls[-1] == (1, 4, 84, 84)  # the env that played its one game no longer asks the agent
    assert np.all(scores >= 0) and np.all(scores % 10 == 0)  # raw MsPacman points, not clipped rewards


def test_evaluate_reports_mean_and_std(nature_policy):
    r = evaluate(nature_policy, Games("MsPacman", n_episodes=2, seed=1))
    assert r["n_episodes"] == 2 and r["mean"] >= 0 and r["std"] >= 0 and r["actions"] == "sampled"
    assert Games.from_record("MsPacman", r) == Games("MsPacman", n_episodes=2, seed=1)  # enough to replay it


def test_argmax_actions_clean_attacked_and_recovered(bam_policy):
    obs = (torch.rand(4, 4, 84, 84) * 255).to(torch.uint8)
    clean = policy_actions(bam_policy, deterministic=True)(obs)
    with torch.no_grad():
        assert np.array_equal(clean, obs_logits(bam_policy, obs.float() / 255).argmax(1).numpy())
    assert policy_actions(bam_policy, True, Setting(0.1, pgd_steps=3))(obs).shape == (4,)
    assert policy_actions(bam_policy, True, Setting(0.1, "mask", pgd_steps=3))(obs).shape == (4,)


def test_sampled_actions_follow_the_policy_and_the_seed(bam_policy):
    obs = (torch.rand(1, 4, 84, 84) * 255).to(torch.uint8).expand(4000, -1, -1, -1)
    with torch.no_grad():
        probs = obs_logits(bam_policy, obs[:1].float() / 255).softmax(1)[0].numpy()
    draw = lambda seed: policy_actions(bam_policy, generator=torch.Generator().manual_seed(seed))(obs)
    a = draw(1)
    assert np.array_equal(a, draw(1)) and not np.array_equal(a, draw(2))
    freq = np.bincount(a, minlength=len(probs)) / len(a)
    assert np.abs(freq - probs).max() < 0.03  # 4,000 draws: the standard error is under 0.008


def test_random_actions_are_uniform_and_seeded():
    obs = torch.zeros(9000, 4, 84, 84, dtype=torch.uint8)
    a = random_actions(9, seed=3)(obs)
    assert np.array_equal(a, random_actions(9, seed=3)(obs)) and not np.array_equal(a, random_actions(9, seed=4)(obs))
    assert np.abs(np.bincount(a, minlength=9) / len(a) - 1 / 9).max() < 0.02


def test_standard_errors_apart_is_the_welch_statistic():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([4.0, 6.0, 8.0])
    assert np.isclose(standard_errors_apart(a, b), 4.0 / np.sqrt(1 / 3 + 4 / 3))
    assert standard_errors_apart(a, a) == 0.0 and standard_errors_apart([5, 5], [6, 6]) == float("inf")


def test_a_game_cut_at_the_step_cap_says_so(nature_policy):
    r = evaluate(nature_policy, Games("Breakout", n_episodes=2, seed=0, max_steps=50), deterministic=True)
    assert r["truncated"] + sum(l < 50 for l in r["lengths"]) == 2 and max(r["lengths"]) <= 50
    assert r["max_steps"] == 50


def test_games_are_validated_once_and_an_old_record_replays_without_fire():
    with pytest.raises(ValueError, match="n_episodes must be at least 1"):
        Games("MsPacman", n_episodes=0)
    with pytest.raises(ValueError, match="unknown backend"):
        Games("MsPacman", backend="ale")
    with pytest.raises(ValueError, match="MsPacman has no FIRE action"):
        Games("MsPacman", fire=True)
    assert Games("Breakout").fire and Games("Breakout", n_episodes=3).n_envs == 3
    old = {"n_episodes": 10, "seed": 1000, "backend": "envpool"}  # a sidecar's evaluation before the adapter
    assert Games.from_record("Breakout", old) == Games("Breakout", 10, 1000, fire=False)
