"""The benchmarks' own logic (not their timings): which arms they run and which earlier rows they keep."""

import json

import numpy as np
import pandas as pd

from benchmarks.env_throughput import rate
from benchmarks.learning_parity import kept_rows, parity_arms
from barrel_lib.method.envs import make_vec_env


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


def test_park_precision_measures_rounding_against_an_unrounded_policy():
    import torch

    from benchmarks.park_precision import compare, log_probs, rounded
    from barrel_lib.method.models import build_policy

    torch.manual_seed(0)
    policy = build_policy("nature", 4)
    states = torch.rand(16, 4, 84, 84)
    p = log_probs(policy, states)
    same = compare(p, p)
    assert same == {"kl": 0.0, "argmax_same": 1.0}
    half, change16 = rounded(policy, torch.float16)
    _, change_bf16 = rounded(policy, torch.bfloat16)
    assert 0 < change16 < change_bf16 < 0.01  # bfloat16 keeps 3 fewer mantissa bits than float16
    assert all(v.dtype == torch.float32 for v in half.values() if v.is_floating_point())  # rounded, then back
    policy.load_state_dict(half)
    assert abs(compare(p, log_probs(policy, states))["kl"]) < 1e-6  # float error can make it a hair negative


def test_precision_parity_compares_one_batchs_gradient_in_both_precisions():
    from benchmarks.precision_parity import gradient_check, late_scores
    from barrel_lib.training.reference import arm_fifths
    from barrel_lib.training.ppo import make_ppo, make_train_env

    model = make_ppo(make_train_env("MsPacman", 0, False), "nature", 0, device="cpu")
    model.learn(1024)  # one rollout and its update: the buffer holds the batches
    grads = gradient_check(model)
    assert 0.9 < grads["cosine"] < 1.0 and grads["relative_difference"] > 0  # bf16 really computed, and close
    assert -1.0 <= grads["cosine_between_batches"] < 1.0
    assert model.policy.features_extractor.precision == "float32"  # restored
    assert all(p.grad is None or not p.grad.any() for p in model.policy.parameters())
    rows = pd.DataFrame({"arm": ["float32"] * 5 + ["bfloat16"] * 5, "timesteps": list(range(100_000, 1_100_000, 200_000)) * 2,
                         "score": [1, 2, 3, 10, 20, 1, 2, 3, 30, 40.0]})
    assert late_scores(arm_fifths(rows)) == {"float32": 15.0, "bfloat16": 35.0}


def test_compile_speed_times_an_update_to_the_parameters_and_a_pgd_step_to_the_input_only():
    import torch

    from benchmarks.compile_speed import input_pass, update_pass
    from barrel_lib.method.models import build_policy

    policy = build_policy("bam", 6)
    x = torch.rand(4, 4, 84, 84) * 255
    update_pass(policy, policy.features_extractor, x)
    assert all(p.grad is not None for p in policy.parameters() if p.requires_grad)
    policy.zero_grad(set_to_none=True)
    g = input_pass(policy, policy.features_extractor, x)
    assert g.shape == x.shape and g.abs().sum() > 0
    assert all(p.grad is None for p in policy.parameters()) and all(p.requires_grad for p in policy.parameters())


def test_pgd_precision_judges_every_arms_examples_in_float32_from_the_same_start_for_bf16():
    from benchmarks.pgd_precision import ARMS, attack_batches, summarize, training_states
    from barrel_lib.core.precision import pgd_verdict
    from barrel_lib.training.ppo import make_ppo, make_train_env

    policy = make_ppo(make_train_env("MsPacman", 0, False), "nature", 0, device="cpu").policy
    batches = training_states(policy, "MsPacman", 2, seed=0)
    assert len(batches) == 2 and batches[0].shape == (8, 4, 84, 84) and 0 <= batches[0].min() and batches[0].max() <= 1
    df = attack_batches(policy, batches, seed=0)
    assert policy.features_extractor.precision == "float32"  # restored
    assert len(df) == 2 * 8 * len(ARMS)
    agree = df.groupby("arm").sign_agreement_with_float32.mean()
    assert agree["float32"] == 1.0
    # bf16 starts where float32 does, the restart elsewhere: bf16's signs follow float32's more closely
    assert agree["bfloat16"] > agree["float32_restart"]
    summary = summarize(df.assign(model="MsPacman/nature"))
    assert set(summary.arm) == set(ARMS) and (summary.states == 16).all()
    assert summary.set_index("arm").minus_float32["float32"] == 0.0
    assert isinstance(pgd_verdict(summary)[0], bool)


def test_adv_buffer_rounding_compares_attacked_states_as_acted_on_and_as_stored():
    import torch

    from benchmarks.adv_buffer_rounding import rounding_effect, stored
    from barrel_lib.method.models import build_policy

    policy = build_policy("nature", 4)
    attacked = np.tile(np.array([0.5, 254.99, 7.0], dtype=np.float32), (2, 4, 84, 28))  # (2, 4, 84, 84)
    kept = stored(policy, attacked)
    assert kept.shape == attacked.shape and (kept[..., :3] == torch.tensor([0.0, 254.0, 7.0])).all()  # the floor (uint8)
    torch.manual_seed(0)
    effect = rounding_effect(policy, torch.rand(8, 4, 84, 84), steps=2, generator=torch.Generator().manual_seed(0))
    assert 0.3 < effect["pixel_loss"] < 0.7  # a floor of uniform fractions loses about 0.5
    assert effect["argmax_same"] >= 0.5 and effect["kl"] < 1e-3 and effect["ratio_outside_clip"] == 0.0


def test_keeping_freed_memory_stops_the_update_faulting_its_pages_in():
    """``alloc.keep_freed_memory`` (glibc's mallopt) takes, and a PPO minibatch step then faults far fewer
    pages in than under glibc's defaults (measured: ~10,000 per step, 40 MB, against a few hundred at most)."""
    import os
    import subprocess
    import sys

    from barrel_lib.core.alloc import keep_freed_memory

    def faults(extra: dict) -> dict:
        code = "import json; from benchmarks.malloc_tuning import child; print(json.dumps(child('nature', 8, 1)))"
        env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "BARREL_KEEP"))} | extra
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    # glibc's defaults adapt their mmap threshold as the process frees, so a single short run under them
    # sometimes faults little (a run of 4 steps once counted 0): two runs of 8 steps each way, the default's
    # worse run against the kept one's better
    default = [faults({}) for _ in range(2)]
    kept = [faults({"BARREL_KEEP_FREED_MEMORY": "1"}) for _ in range(2)]
    assert keep_freed_memory() is True  # this project runs on glibc (Debian); a refusal would be a real change
    assert all(k["seconds"] > 0 for k in kept)
    assert min(k["faults"] for k in kept) * 5 < max(d["faults"] for d in default), (default, kept)


def test_draw_variation_pairs_recomputed_attacked_cells_and_flags_other_states(tmp_path):
    from benchmarks.draw_variation import compare_cells, summary

    def cell(folder, name, setting, date, clean, attacked, recovered, game=(0, 0, 1, 1)):
        path = tmp_path / folder / "defense" / "MsPacman" / f"{name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        top2 = [[c, (c + 1) % 5] for c in clean]
        path.write_text(json.dumps({"key": {"setting": setting}, "provenance": {"date": date}, "clean": list(clean),
                                    "attacked": list(attacked), "recovered": list(recovered),
                                    "clean_top2": top2, "game": list(game)}))

    # recomputed, same states: 2 of 4 attacks succeed in the old draw, 4 of 4 in the new; recovery 1 then 0
    cell("old", "a-pgd0.01-mask", "pgd0.01-mask", "d1", [0, 1, 2, 3], [0, 1, 3, 0], [0, 2, 3, 0])
    cell("new", "a-pgd0.01-mask", "pgd0.01-mask", "d2", [0, 1, 2, 3], [1, 2, 3, 0], [1, 2, 3, 0])
    # recomputed on other states
    cell("old", "b-pgd0.05-mask", "pgd0.05-mask", "d1", [0, 1, 2, 3], [1, 1, 2, 3], [1, 1, 2, 3])
    cell("new", "b-pgd0.05-mask", "pgd0.05-mask", "d2", [4, 1, 2, 3], [1, 1, 2, 3], [1, 1, 2, 3])
    # not recomputed (same date), and a clean cell: both left out
    cell("old", "c-pgd0.1-mask", "pgd0.1-mask", "d1", [0, 1], [1, 0], [1, 0], game=(0, 1))
    cell("new", "c-pgd0.1-mask", "pgd0.1-mask", "d1", [0, 1], [1, 0], [1, 0], game=(0, 1))
    cell("old", "a-clean-mask", "clean-mask", "d1", [0, 1], [0, 1], [0, 1], game=(0, 1))
    cell("new", "a-clean-mask", "clean-mask", "d2", [0, 1], [0, 1], [1, 1], game=(0, 1))
    df = compare_cells(tmp_path / "old", tmp_path / "new").set_index("cell")
    assert list(df.index) == ["MsPacman/a-pgd0.01-mask", "MsPacman/b-pgd0.05-mask"]
    a = df.loc["MsPacman/a-pgd0.01-mask"]
    assert a.same_states and (a.successful_old, a.successful_new) == (50.0, 100.0)
    assert (a.reversed_top1_old, a.reversed_top1_new) == (25.0, 0.0)
    assert a.z_successful > 0 > a.z_reversed_top1
    assert not df.loc["MsPacman/b-pgd0.05-mask"].same_states
    text = summary(df.reset_index())
    assert "the states replay in 1" in text and "MsPacman/b-pgd0.05-mask" in text and "largest difference 50.00" in text


def test_side_priority_reads_the_queues_last_step_and_a_processs_cpu_seconds(tmp_path):
    import os

    import pytest

    from benchmarks.side_priority import cpu_seconds, queue_step

    log = tmp_path / "train.log"
    log.write_bytes(b"resuming at step 3060000\n 31%|###| 3060064/10000000 [00:00<3:05:40, 622.97step/s]\r"
                    b" 31%|###| 3073440/10000000 [03:20<36:32:40, 52.65step/s, score=956]")
    assert queue_step(log) == 3073440  # the last count, not the first
    log.write_text("no progress bar here\n")
    with pytest.raises(SystemExit, match="make train"):
        queue_step(log)
    before = cpu_seconds(os.getpid())
    sum(i * i for i in range(2_000_000))
    assert cpu_seconds(os.getpid()) > before  # about 0.1 s of work, ten ticks
