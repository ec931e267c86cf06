import numpy as np
import torch

from barrel_lib.evaluation import evaluate, greedy_actions, play
from barrel_lib.models import obs_logits


def test_play_gives_each_env_its_quota_of_whole_games():
    calls = []

    def act(obs: torch.Tensor) -> np.ndarray:
        calls.append(obs.shape)
        return np.random.default_rng(len(calls)).integers(0, 9, obs.shape[0])

    scores = play(act, "MsPacman", n_episodes=3, n_envs=2)
    assert len(scores) == 3 and calls[0] == (2, 4, 84, 84)
    assert np.all(scores >= 0) and np.all(scores % 10 == 0)  # raw MsPacman points, not clipped rewards


def test_evaluate_reports_mean_and_std(nature_policy):
    r = evaluate(nature_policy, "MsPacman", n_episodes=2, seed=1)
    assert r["n_episodes"] == 2 and r["mean"] >= 0 and r["std"] >= 0


def test_greedy_actions_clean_attacked_and_recovered(bam_policy):
    obs = (torch.rand(4, 4, 84, 84) * 255).to(torch.uint8)
    clean = greedy_actions(bam_policy)(obs)
    with torch.no_grad():
        assert np.array_equal(clean, obs_logits(bam_policy, obs.float() / 255).argmax(1).numpy())
    assert greedy_actions(bam_policy, epsilon=0.1)(obs).shape == (4,)
    assert greedy_actions(bam_policy, epsilon=0.1, recovery="mask")(obs).shape == (4,)
