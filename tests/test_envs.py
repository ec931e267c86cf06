import numpy as np
import pytest

from barrel_lib.method.envs import FIRE_STALLED, GAMES, fire_after_life_loss, make_vec_env


@pytest.mark.parametrize("backend", ["envpool", "gymnasium"])
@pytest.mark.parametrize("game", list(GAMES))
def test_observation_layout(game, backend):
    env = make_vec_env(game, n_envs=2, seed=0, backend=backend)
    obs = env.reset()
    assert obs.shape == (2, 4, 84, 84) and obs.dtype == np.uint8
    assert env.observation_space.shape == (4, 84, 84)
    obs, rewards, dones, infos = env.step(np.zeros(2, dtype=int))
    assert obs.shape == (2, 4, 84, 84) and rewards.shape == (2,) and len(infos) == 2
    env.close()


def test_unknown_game_lists_valid_names():
    with pytest.raises(ValueError, match="Breakout, MsPacman, SpaceInvaders"):
        make_vec_env("Pong")


def rollout(env, n, seed=0):
    rng = np.random.default_rng(seed)
    obs = [env.reset()]
    out = []
    for _ in range(n):
        o, r, d, infos = env.step(rng.integers(0, env.action_space.n, env.num_envs))
        obs.append(o)
        out.append((r, d, infos))
    return np.stack(obs), out


@pytest.mark.parametrize("backend", ["envpool", "gymnasium"])
def test_seeding_is_reproducible(backend):
    a, _ = rollout(make_vec_env("MsPacman", 2, seed=3, backend=backend), 50)
    b, _ = rollout(make_vec_env("MsPacman", 2, seed=3, backend=backend), 50)
    c, _ = rollout(make_vec_env("MsPacman", 2, seed=4, backend=backend), 50)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("backend", ["envpool", "gymnasium"])
def test_frame_stack_shifts_and_restarts_from_zeros(backend):
    env = make_vec_env("Breakout", 1, seed=0, backend=backend)
    obs = env.reset()
    assert not obs[0, :3].any() and obs[0, 3].any()  # reset: three zero frames, then the first one
    prev = obs
    for _ in range(5):
        obs, _, done, _ = env.step(np.array([1]))
        if not done[0]:
            assert np.array_equal(obs[0, :3], prev[0, 1:])
        prev = obs


@pytest.mark.parametrize("backend", ["envpool", "gymnasium"])
def test_training_clips_rewards_and_ends_episodes_on_life_loss(backend):
    train = make_vec_env("Breakout", 2, seed=0, training=True, backend=backend)
    _, steps = rollout(train, 400)
    rewards = np.concatenate([r for r, _, _ in steps])
    assert set(np.unique(rewards)) <= {-1.0, 0.0, 1.0}
    ends = sum(int(d.sum()) for _, d, _ in steps)
    games = sum(1 for _, _, infos in steps for info in infos if "episode" in info)
    assert ends > games  # Breakout has 5 lives: more episode ends than game ends


def test_evaluation_env_plays_whole_games_with_raw_score():
    env = make_vec_env("MsPacman", 2, seed=0, training=False)
    _, steps = rollout(env, 1500)
    ends = sum(int(d.sum()) for _, d, _ in steps)
    scores = [info["episode"]["r"] for _, _, infos in steps for info in infos if "episode" in info]
    assert ends == len(scores) > 0
    assert max(np.concatenate([r for r, _, _ in steps])) >= 10  # MsPacman pellets score 10: unclipped


def test_envpool_preprocessing_matches_gymnasium_frames():
    """Same emulator start, same actions: identical reset frame, then only a few moving-object pixels differ.

    Greyscale and INTER_AREA resize agree exactly (the reset frame); after steps, envpool's objects sit
    a pixel or two from SB3's (its skip/max-pool order differs slightly), about 0.2% of the frame.
    """
    import envpool
    import gymnasium as gym
    from stable_baselines3.common.atari_wrappers import MaxAndSkipEnv, WarpFrame

    ref = WarpFrame(MaxAndSkipEnv(gym.make("BreakoutNoFrameskip-v4", repeat_action_probability=0.0), skip=4))
    pool = envpool.make_gymnasium("Breakout-v5", num_envs=1, seed=0, noop_max=1, use_fire_reset=False, stack_num=1,
                                  episodic_life=False, reward_clip=False, repeat_action_probability=0.0)
    g, _ = ref.reset(seed=0)
    f = pool.reset()[0][0, 0]
    assert np.array_equal(f, g[..., 0])  # the reset frame is identical
    rng = np.random.default_rng(1)
    mismatch = []
    for _ in range(20):
        a = int(rng.integers(0, 4))
        g, *_ = ref.step(a)
        f = pool.step(np.array([a]))[0][0, 0]
        mismatch.append((f != g[..., 0]).mean())
    assert max(mismatch) < 0.005


def play_noops(env, steps):
    """No-op actions for ``steps`` agent steps: (agent steps, episode ends, the first game's info, lives seen)."""
    env.reset()
    ends, first = 0, None
    for t in range(1, steps + 1):
        _, _, done, infos = env.step(np.zeros(env.num_envs, dtype=int))
        ends += int(done[0])
        if "episode" in infos[0]:
            first = dict(infos[0]["episode"], steps=t, truncated=infos[0]["TimeLimit.truncated"])
            break
    env.close()
    return ends, first


@pytest.mark.parametrize("game", list(GAMES))
def test_only_breakout_waits_for_fire_after_a_life_loss(game):
    """Why FIRE_STALLED is Breakout alone: without FIRE, no-op play stands still in Breakout from its first
    life loss on (the cap cuts the game), while SpaceInvaders and MsPacman play on to game over."""
    ends, game_info = play_noops(make_vec_env(game, 1, seed=0, training=False, fire=False, max_episode_steps=3000), 3000)
    assert game_info["truncated"] == (game == "Breakout")
    assert (game in FIRE_STALLED) == (game == "Breakout")


@pytest.mark.parametrize("backend", ["envpool", "gymnasium"])
@pytest.mark.parametrize("training", [True, False])
def test_fire_after_a_life_loss_lets_breakout_go_on_as_sb3s_wrappers_do(backend, training):
    ends, game_info = play_noops(make_vec_env("Breakout", 1, seed=0, training=training, backend=backend,
                                              max_episode_steps=3000), 3000)
    assert not game_info["truncated"] and game_info["steps"] < 300  # five balls served and lost
    assert ends == (5 if training else 1)  # training: one episode per life
    if backend == "envpool":  # its lengths are in agent steps: the game counts 3 helped steps per lost life
        assert game_info["l"] == game_info["steps"] + 3 * 4


def test_the_env_cannot_press_fire_where_a_game_has_none():
    with pytest.raises(ValueError, match="MsPacman has no FIRE action"):
        make_vec_env("MsPacman", 1, fire=True)
    assert fire_after_life_loss("Breakout") and not fire_after_life_loss("SpaceInvaders")
    assert fire_after_life_loss("SpaceInvaders", True) and not fire_after_life_loss("Breakout", False)
