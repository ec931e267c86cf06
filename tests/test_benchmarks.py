"""The benchmarks' own logic (not their timings): which arms they run and which earlier rows they keep."""

import json

import numpy as np
import pandas as pd

from benchmarks.env_throughput import rate
from benchmarks.learning_parity import kept_rows, parity_arms
from barrel_lib.envs import make_vec_env


def test_learning_parity_has_a_no_fire_arm_only_where_the_adapter_presses_fire():
    assert list(parity_arms("Breakout", 0)) == ["stock", "ours", "ours-no-fire"]
    assert list(parity_arms("MsPacman", 0)) == ["stock", "ours"]


def test_rerunning_some_arms_keeps_the_others_rows_only_from_the_same_protocol(tmp_path):
    path = tmp_path / "learning_parity_Breakout.csv"
    pd.DataFrame({"arm": ["stock", "stock", "ours"], "timesteps": [10, 20, 10], "score": [1.0, 2.0, 3.0]}).to_csv(path, index=False)
    params = {"game": "Breakout", "steps": 300000, "seed": 0}
    runs = {"stock": {"steps_per_s": 255.0}, "ours": {"steps_per_s": 284.0}}
    path.with_suffix(".json").write_text(json.dumps({"parameters": {**params, "runs": runs}}))
    rows, kept_runs = kept_rows(path, params, ["ours"])
    assert list(rows.arm) == ["stock", "stock"] and kept_runs == {"stock": {"steps_per_s": 255.0}}
    rows, kept_runs = kept_rows(path, {**params, "steps": 100000}, ["ours"])  # another budget: nothing kept
    assert rows.empty and kept_runs == {}
    assert kept_rows(tmp_path / "none.csv", params, ["ours"])[0].empty


def test_env_throughput_counts_the_episode_ends_of_its_run():
    actions = np.zeros((100, 2), dtype=int)
    steps_per_s, ends = rate(make_vec_env("Breakout", 2, seed=0, training=True), actions)
    env = make_vec_env("Breakout", 2, seed=0, training=True)
    env.reset()
    assert steps_per_s > 0 and ends == sum(int(env.step(a)[2].sum()) for a in actions) > 0  # no-ops lose balls
