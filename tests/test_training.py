import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
import torch
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecEnvWrapper

from barrel_lib import train as cli
from barrel_lib.training.checkpoints import load_checkpoint
from barrel_lib.method.models import build_policy
from barrel_lib.method.envs import make_vec_env
from barrel_lib.training.config import PARKED_FILES, RESUME_FILE
from barrel_lib.training.resume import discard_parked, park
from barrel_lib.training.ppo import AdversarialObservations, ChannelsLastRolloutBuffer, make_ppo, make_train_env
from barrel_lib.training.locks import RunLocked, exclusive
from barrel_lib.training.config import TrainConfig, sidecar_mismatches
from barrel_lib.training.history import append_games, learning_curve, truncate_log
from barrel_lib.training.run import train


def tiny(tmp_path, game="MsPacman", arch="nature", adversarial=False, **kw):
    """A config that trains in seconds, with every folder under tmp_path; float32, so that a test does not
    depend on which precision ``auto`` picks on this machine (``tests/test_precision.py`` tests that)."""
    base = dict(precision="float32", timesteps=1024, eval_episodes=1, save_every=512, adv_steps=2, runs_dir=tmp_path / "runs",
                models_dir=tmp_path / "models", training_dir=tmp_path / "training", parked_dir=tmp_path / "partial")
    return TrainConfig(game, arch, adversarial, **{**base, **kw})


class Recorder(VecEnvWrapper):
    """Keeps every clean observation batch the inner env returns."""

    def __init__(self, venv):
        super().__init__(venv)
        self.seen = []

    def reset(self):
        self.seen.append(self.venv.reset())
        return self.seen[-1]

    def step_wait(self):
        obs, r, d, i = self.venv.step_wait()
        self.seen.append(obs)
        return obs, r, d, i


def test_adversarial_wrapper_perturbs_exactly_every_10th_step_within_epsilon():
    rec = Recorder(make_vec_env("MsPacman", n_envs=2, seed=0))
    env = AdversarialObservations(rec, period=10, epsilon=0.1, steps=3)
    env.policy = build_policy("nature", 9).eval()
    seen = [env.reset()] + [env.step(np.zeros(2, dtype=int))[0] for _ in range(25)]
    assert env.attacked_steps == [10, 20]
    for k, (obs, clean) in enumerate(zip(seen, rec.seen), start=1):
        if k % 10 == 0:
            diff = obs.astype(np.float64) - clean
            assert obs.dtype == np.float32 and np.abs(diff).max() <= 25.5 + 1e-3 and np.abs(diff).max() > 1
            assert obs.min() >= 0 and obs.max() <= 255
        else:
            assert obs.dtype == np.uint8 and np.array_equal(obs, clean)


def test_adversarial_wrapper_needs_a_policy():
    env = AdversarialObservations(make_vec_env("MsPacman", n_envs=1, seed=0), period=1)
    with pytest.raises(RuntimeError, match="policy must be set"):
        env.reset()


def test_ppo_uses_rl_zoo_atari_hyperparameters():
    model = make_ppo(make_vec_env("MsPacman", n_envs=8, seed=0), "bam", 0, device="cpu")
    assert (model.n_steps, model.n_epochs, model.batch_size, model.ent_coef, model.vf_coef) == (128, 4, 256, 0.01, 0.5)
    assert model.learning_rate(1.0) == pytest.approx(2.5e-4) and model.learning_rate(0.5) == pytest.approx(1.25e-4)
    assert model.clip_range(1.0) == pytest.approx(0.1) and model.clip_range(0.0) == 0.0


@pytest.mark.parametrize("adversarial", [False, True], ids=["plain", "adversarial"])
def test_the_channels_last_buffer_trains_bitwise_as_sb3s_own(adversarial):
    """One rollout and update from the same seed with each buffer: the same parameters, bit for bit; the
    minibatches reach conv1 channels-last, and attacked observations are stored as their floor, as SB3 does."""
    models = {}
    for buffer in (RolloutBuffer, ChannelsLastRolloutBuffer):  # each constructor reseeds every generator
        model = make_ppo(make_train_env("MsPacman", 0, adversarial, steps=2), "nature", 0, device="cpu",
                         rollout_buffer_class=buffer)
        model.learn(1024)
        models[buffer] = model
    stock, ours = models[RolloutBuffer], models[ChannelsLastRolloutBuffer]
    for (name, a), b in zip(stock.policy.state_dict().items(), ours.policy.state_dict().values()):
        assert torch.equal(a, b), name
    batch = next(ours.rollout_buffer.get(256)).observations
    assert batch.shape == (256, 4, 84, 84) and batch.dtype == torch.uint8
    assert batch.is_contiguous(memory_format=torch.channels_last)
    assert np.array_equal(ours.rollout_buffer.observations, np.moveaxis(stock.rollout_buffer.observations, 1, -1))
    buf = ChannelsLastRolloutBuffer(1, stock.observation_space, stock.action_space, "cpu", n_envs=1)
    attacked = np.full((1, 4, 84, 84), 127.9, dtype=np.float32)
    buf.add(attacked, np.zeros(1), np.zeros(1), np.zeros(1), torch.zeros(1), torch.zeros(1))
    assert (buf.observations == 127).all()


@pytest.mark.parametrize("arch,adv", [("nature", False), ("bam", False), ("nature", True), ("bam", True)])
def test_each_regime_trains_end_to_end_and_exports(tmp_path, arch, adv):
    cfg = tiny(tmp_path, arch=arch, adversarial=adv)
    out = train(cfg)
    policy, meta = load_checkpoint(out, arch)
    assert out == cfg.checkpoint and cfg.is_done()
    assert meta["timesteps"] == 1024 and meta["adversarial"] == adv and meta["evaluation"]["n_episodes"] == 1
    assert meta["evaluation"]["actions"] == "sampled" and meta["evaluation_argmax"]["actions"] == "argmax"
    assert meta["precision"] == "float32" and meta["training"]["segments"][0]["end_step"] == 1024
    assert meta["command"] == cfg.command() and sidecar_mismatches(cfg, meta) == []
    assert (cfg.run_dir / RESUME_FILE).exists() and cfg.curve.exists()
    assert meta["weights_dtype"] == "float16" and {v.dtype for v in policy.parameters()} == {torch.float32}


def test_the_bam_form_is_a_cell_of_its_own_and_recorded_in_the_sidecar(tmp_path):
    cfg = tiny(tmp_path, arch="bam", adversarial=True, bam_form="product")
    assert cfg.name == "bam_adv-t1024-pgd10x0.1x2-bamproduct" and "--bam-form product" in cfg.command()
    policy, meta = load_checkpoint(train(cfg), "bam")
    assert meta["bam_form"] == "product" and policy.features_extractor.bam.form == "product"
    assert sidecar_mismatches(cfg, meta) == [] and sidecar_mismatches(cfg.replace(bam_form="sum"), meta) != []
    with pytest.raises(ValueError, match="--arch bam only"):
        TrainConfig("MsPacman", "nature", bam_form="product")


def test_a_cell_is_named_by_its_regime_plus_what_differs_from_the_paper():
    assert TrainConfig("MsPacman", "bam", True).name == "bam_adv"
    assert TrainConfig("MsPacman", "bam", True, seed=1, timesteps=10_000_000).name == "bam_adv-seed1-t10000000"
    assert TrainConfig("MsPacman", "nature", False, adv_steps=3).name == "nature"  # PGD settings matter only with --adv
    assert TrainConfig("MsPacman", "nature", False, adv_steps=3).command() == "python -m barrel_lib.train --game MsPacman --arch nature"
    assert TrainConfig("Breakout", "bam", True, seed=2).command() == \
        "python -m barrel_lib.train --game Breakout --arch bam --adv --seed 2"


def test_breakout_cells_press_fire_after_a_life_loss_and_a_cell_that_differs_is_named_so():
    assert TrainConfig("Breakout", "bam", True).fire and TrainConfig("Breakout", "bam", True).name == "bam_adv"
    assert not TrainConfig("SpaceInvaders", "bam", True).fire and not TrainConfig("MsPacman", "bam").fire
    off = TrainConfig("Breakout", "nature", fire=False)
    assert off.name == "nature-nofire" and off.command().endswith("--fire no")
    assert TrainConfig("SpaceInvaders", "nature", fire=True).name == "nature-fire"
    args = cli.parser().parse_args(["--game", "Breakout", "--arch", "nature", "--fire", "no"])
    assert args.fire is False
    with pytest.raises(SystemExit):
        cli.parser().parse_args(["--game", "Breakout", "--arch", "nature", "--fire", "maybe"])
    with pytest.raises(ValueError, match="MsPacman has no FIRE action"):
        TrainConfig("MsPacman", "nature", fire=True)


def test_a_run_trained_in_another_env_protocol_is_not_resumed(tmp_path):
    cfg = tiny(tmp_path, game="SpaceInvaders", arch="nature")
    cfg.run_dir.mkdir(parents=True)
    (cfg.run_dir / "latest.zip").write_bytes(b"")  # never read: the protocol check comes first
    (cfg.run_dir / "latest.json").write_text(json.dumps({"num_timesteps": 512, "fire_after_life_loss": True}))
    with pytest.raises(ValueError, match="trained with fire_after_life_loss=True.*nature-t1024-fire"):
        train(cfg, resume=True)


@pytest.mark.parametrize("bad,match", [
    (dict(game="Pong"), "unknown game"), (dict(arch="resnet"), "unknown architecture"),
    (dict(precision="fp16"), "unknown precision"), (dict(timesteps=0), "timesteps must be"),
    (dict(adv_epsilon=25.5), "outside"), (dict(seed=-1), "seed must be"),
])
def test_bad_configs_are_refused_once_at_the_entry(bad, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**{"game": "MsPacman", "arch": "bam", **bad})


def test_a_run_that_is_being_trained_cannot_be_started_twice(tmp_path):
    cfg = tiny(tmp_path)
    with exclusive(cfg.runs_dir / cfg.game / f".{cfg.name}.lock", "x"):
        with pytest.raises(RunLocked, match="already running"):
            train(cfg)


def test_existing_run_without_resume_is_refused(tmp_path):
    cfg = tiny(tmp_path)
    train(cfg)
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg)


def test_kill_9_then_resume_reaches_the_same_budget(tmp_path):
    args = [sys.executable, "-m", "barrel_lib.train", "--game", "MsPacman", "--arch", "nature",
            "--timesteps", "4096", "--save-every", "1024", "--eval-episodes", "1",
            "--runs-dir", str(tmp_path / "runs"), "--models-dir", str(tmp_path / "models"),
            "--training-dir", str(tmp_path / "training"), "--parked-dir", str(tmp_path / "partial")]
    marker = tmp_path / "runs" / "MsPacman" / "nature-t4096" / "latest.json"
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 600
    while not marker.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    saved = json.loads(marker.read_text())["num_timesteps"]
    assert 1024 <= saved < 4096
    done = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"at step {saved} of 4096" in done.stdout
    _, meta = load_checkpoint(tmp_path / "models" / "MsPacman" / "nature-t4096.safetensors", "nature")
    assert meta["timesteps"] == 4096
    segments = meta["training"]["segments"]  # the killed process's stretch and the resumed one, none twice
    assert segments[0]["start_step"] == 0 and segments[-1]["end_step"] == 4096
    assert all(a["end_step"] == b["start_step"] for a, b in zip(segments, segments[1:]))


def test_a_parked_run_resumes_on_a_fresh_machine_and_is_discarded_once_exported(tmp_path):
    first = tiny(tmp_path, timesteps=2048)
    run, parked = first.run_dir, first.parked
    train(first.replace(timesteps=1024, runs_dir=tmp_path / "runs1"))  # the same run, stopped at 1024 steps
    shutil.copytree(tmp_path / "runs1" / "MsPacman" / "nature-t1024", run)
    park(run, parked)
    assert sorted(p.name for p in parked.iterdir()) == sorted(PARKED_FILES)
    # the park is compact: Adam's state is gone, the weights are the run's in float16
    from safetensors.torch import load_file

    small, full = load_file(str(parked / RESUME_FILE)), load_file(str(run / RESUME_FILE))
    assert not any(k.startswith("optimizer/") for k in small) and any(k.startswith("optimizer/") for k in full)
    for k, v in small.items():
        assert v.dtype == torch.float16
        torch.testing.assert_close(v.float(), full[k], rtol=1e-3, atol=1e-4)
    assert (parked / RESUME_FILE).stat().st_size < 0.25 * (run / RESUME_FILE).stat().st_size
    log = (run / "episodes.csv").read_text()
    shutil.rmtree(tmp_path / "runs")  # the machine comes back fresh: only what was committed is left
    out = train(first, resume=True)
    policy, meta = load_checkpoint(out, "nature")
    assert meta["timesteps"] == 2048 and {v.dtype for v in policy.parameters()} == {torch.float32}
    assert (run / "episodes.csv").read_text().startswith(log)  # the game log came back and goes on
    assert not parked.exists()


def test_a_park_at_a_snapshot_holds_zero_differences_and_a_fresh_machine_resumes_from_the_snapshots(tmp_path, monkeypatch, capsys):
    """A park taken while the run stood at a snapshot's step is a park by delta whose differences are all zeros
    (its latest.json names the snapshot); a fresh machine resumes from the snapshot's weights and trains the run
    to its budget. A copy at another step, or a snapshot with other weights, is refused before anything is
    written."""
    from safetensors.torch import load_file, save_file

    import barrel_lib.training.run as run_module
    from barrel_lib.training.config import DELTA_FILE, WEIGHTS_FROM
    from barrel_lib.training.resume import park_at_snapshot, save_resume_point

    cfg = tiny(tmp_path, timesteps=2048, snapshots=[1024], save_every=1024)
    at = tmp_path / "copy-at-1024"  # the run folder as it stood right after the snapshot's export
    real = run_module.export_snapshot

    def export_and_copy(c, model, step, history):
        out = real(c, model, step, history)
        at.mkdir()
        save_resume_point(model, at, history)
        shutil.copy2(c.run_dir / "episodes.csv", at / "episodes.csv")
        return out

    monkeypatch.setattr(run_module, "export_snapshot", export_and_copy)
    train(cfg)
    snapshot = cfg.snapshot_checkpoint(1024)
    with pytest.raises(ValueError, match="holds step 2048 .* step 1024"):
        park_at_snapshot(cfg.run_dir, cfg.parked, snapshot)  # the finished run is not at the snapshot's step
    cli.main(["--game", "MsPacman", "--arch", "nature", "--timesteps", "2048", "--snapshots", "1024",
              *[x for k in ("runs_dir", "models_dir", "training_dir", "parked_dir")
                for x in (f"--{k.replace('_', '-')}", str(getattr(cfg, k)))], "--park", "--park-from", str(at)])
    assert sorted(p.name for p in cfg.parked.iterdir()) == sorted(["episodes.csv", "latest.json", DELTA_FILE])
    assert all(not d.any() for d in load_file(str(cfg.parked / DELTA_FILE)).values())
    with pytest.raises(SystemExit, match="--park-from parks one cell"):
        cli.main(["--all", "--park", "--park-from", str(at)])  # the queue's park would ignore it
    marker = json.loads((cfg.parked / "latest.json").read_text())
    assert marker["num_timesteps"] == 1024 and (cfg.parked / marker[WEIGHTS_FROM]).resolve() == snapshot.resolve()
    assert cfg.resume_point(parked_only=True)["num_timesteps"] == 1024  # the queue's tables see the park
    shutil.rmtree(tmp_path / "runs")  # a fresh machine: the park and the snapshot are what git holds
    cfg.checkpoint.unlink()
    out = train(cfg, resume=True)
    assert "at step 1024 of 2048" in capsys.readouterr().out
    assert load_checkpoint(out, "nature")[1]["timesteps"] == 2048 and not cfg.parked.exists()
    other = {k: v + 1 if v.is_floating_point() else v for k, v in load_file(str(snapshot)).items()}
    save_file(other, str(snapshot))
    with pytest.raises(ValueError, match="is not the snapshot"):
        park_at_snapshot(at, cfg.parked, snapshot)
    assert not cfg.parked.exists()


def test_a_park_after_a_snapshot_holds_its_weights_as_differences_and_resumes_bit_for_bit(tmp_path, capsys):
    """A run past one of its snapshots parks its float16 weights as differences from the snapshot's (no weights
    file); a fresh machine adds them back to exactly the weights a plain compact park holds and resumes from
    them. A snapshot changed after the park, or a park without the snapshot's digest, is refused, not resumed
    from."""
    from safetensors.torch import load_file, save_file

    from barrel_lib.training.config import DELTA_FILE, WEIGHTS_DELTA, WEIGHTS_FROM, WEIGHTS_SHA256
    from barrel_lib.training.checkpoints import weights
    from barrel_lib.training.resume import unpark

    cfg = tiny(tmp_path, timesteps=2048, snapshots=[1024], save_every=1024)
    train(cfg)
    cfg.checkpoint.unlink()  # the run stands past its snapshot, not shipped yet
    snapshot = cfg.snapshot_checkpoint(1024)
    assert cfg.park_base() == snapshot
    plain = park(cfg.run_dir, tmp_path / "plain")  # the compact park without a base, to compare with
    cli.main(["--game", "MsPacman", "--arch", "nature", "--timesteps", "2048", "--snapshots", "1024",
              *[x for k in ("runs_dir", "models_dir", "training_dir", "parked_dir")
                for x in (f"--{k.replace('_', '-')}", str(getattr(cfg, k)))], "--park"])
    assert sorted(p.name for p in cfg.parked.iterdir()) == sorted(["episodes.csv", "latest.json", DELTA_FILE])
    marker = json.loads((cfg.parked / "latest.json").read_text())
    assert marker[WEIGHTS_DELTA] == DELTA_FILE and (cfg.parked / marker[WEIGHTS_FROM]).resolve() == snapshot.resolve()
    assert cfg.resume_point(parked_only=True)["num_timesteps"] == 2048
    expected = load_file(str(plain / RESUME_FILE))
    assert unpark(cfg.parked, tmp_path / "rebuilt")
    rebuilt = load_file(str(tmp_path / "rebuilt" / RESUME_FILE))
    assert rebuilt.keys() == expected.keys()
    assert all(torch.equal(rebuilt[k].view(torch.int16), expected[k].view(torch.int16)) for k in expected)
    assert any(not torch.equal(expected[k], load_file(str(snapshot))[k.removeprefix("policy/")]) for k in expected)
    shutil.rmtree(tmp_path / "runs")  # a fresh machine: the park and the snapshot are what git holds
    out = train(cfg, resume=True)
    assert "at step 2048 of 2048" in capsys.readouterr().out
    policy, _ = load_checkpoint(out, "nature")
    ours = {f"policy/{k}": v for k, v in weights(policy).items()}
    assert all(torch.equal(ours[k], expected[k].float()) for k in expected)
    park(cfg.run_dir, cfg.parked, base=snapshot)  # parked again, then the snapshot changes under it
    save_file({k: v + 1 for k, v in load_file(str(snapshot)).items()}, str(snapshot))
    with pytest.raises(ValueError, match="has changed since"):
        unpark(cfg.parked, tmp_path / "fresh")
    marker = json.loads((cfg.parked / "latest.json").read_text())
    (cfg.parked / "latest.json").write_text(json.dumps({k: v for k, v in marker.items() if k != WEIGHTS_SHA256}))
    with pytest.raises(ValueError, match="park the run again"):  # a park that cannot say which snapshot it needs
        unpark(cfg.parked, tmp_path / "fresh")
    assert not (tmp_path / "fresh").exists()


def test_a_parked_run_further_along_is_kept(tmp_path):
    parked = tmp_path / "partial"
    parked.mkdir()
    (parked / "latest.json").write_text(json.dumps({"num_timesteps": 300_000}))
    discard_parked(parked, 1024)
    assert parked.exists()
    discard_parked(parked, 300_000)
    assert not parked.exists()


def test_parking_a_run_that_does_not_exist_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="no latest.safetensors"):
        park(tmp_path / "runs" / "MsPacman" / "bam_adv", tmp_path / "partial")


def test_a_park_whose_zip_and_step_count_disagree_is_refused(tmp_path, monkeypatch):
    """A run saving while it is parked leaves a zip of one step and a latest.json of another: refused."""
    cfg = tiny(tmp_path)
    train(cfg)
    marker = cfg.run_dir / "latest.json"
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "num_timesteps": 512}))
    monkeypatch.setattr(time, "sleep", lambda s: None)
    with pytest.raises(RuntimeError, match="latest.safetensors holds step 1024 but latest.json says 512 after 3 tries"):
        park(cfg.run_dir, cfg.parked)


def test_learning_curve_bins_games_and_survives_an_empty_log(tmp_path):
    log = tmp_path / "episodes.csv"
    log.write_text("timesteps,score,length,wall_time\n")
    assert len(pd.read_csv(learning_curve(log, tmp_path / "empty.csv"))) == 0
    rows = "".join(f"{t},{t // 10},100,0\n" for t in range(100, 10_100, 100))
    log.write_text("timesteps,score,length,wall_time\n" + rows)
    curve = pd.read_csv(learning_curve(log, tmp_path / "c.csv", points=10))
    assert len(curve) == 10 and curve["games"].sum() == 100
    assert curve["score"].is_monotonic_increasing


def test_resuming_drops_the_games_logged_after_the_checkpoint(tmp_path):
    log = tmp_path / "episodes.csv"
    log.write_text("timesteps,score,length,wall_time\n100,1,9,0\n240,2,9,0\n300,99,9,0\n")
    assert truncate_log(log, 240) == 1  # killed after the game at 300; the checkpoint was at 240
    assert pd.read_csv(log)["score"].tolist() == [1, 2]
    assert truncate_log(log, 240) == 0 and truncate_log(tmp_path / "none.csv", 0) == 0


def test_the_game_log_keeps_one_line_end_across_a_resume(tmp_path):
    log = tmp_path / "episodes.csv"
    log.write_text("timesteps,score,length,wall_time\n")
    append_games(log, 100, [{"r": 1.0, "l": 9}, {"r": 2.0, "l": 9}])
    append_games(log, 300, [{"r": 99.0, "l": 9}])
    truncate_log(log, 240)
    append_games(log, 400, [{"r": 3.0, "l": 9}])
    assert b"\r" not in log.read_bytes()
    assert pd.read_csv(log)["score"].tolist() == [1, 2, 3]


def test_a_stopped_process_does_not_count_its_pause_as_training_time(tmp_path, monkeypatch):
    from barrel_lib.training import history as training

    clock = iter([100.0, 100.5, 101.0, 401.0, 401.5, 401.5, 402.0])  # start, steps, a 300 s SIGSTOP, steps, update
    monkeypatch.setattr(training.time, "perf_counter", lambda: next(clock))
    h = training.RunHistory(tmp_path)
    h.start(0, "float32")
    for _ in range(4):
        h.tick()
    h.update(1024)
    seg = h.segments[-1]
    assert seg["paused_seconds"] == 300.0 and seg["seconds"] == 2.0  # 302 s of wall clock, 2 of training


def test_a_run_exports_snapshot_agents_on_the_way_without_changing_what_it_trains(tmp_path):
    """Snapshots (issue 35): the run's policy at each step exported as a shipped agent, once, and the run's
    random draws left as they were, so the final weights are bitwise those of the same run without snapshots."""
    plain = tiny(tmp_path / "plain", timesteps=2048)
    snapped = tiny(tmp_path / "snapped", timesteps=2048, snapshots=[1024])
    assert snapped.name == plain.name and snapped.command() == plain.command()  # snapshots change nothing it trains
    train(plain), train(snapped)
    path = snapped.snapshot_checkpoint(1024)
    policy, meta = load_checkpoint(path, "nature")
    assert path.name == "nature-t2048-at1024.safetensors" and meta["snapshot_of"] == "nature-t2048"
    assert meta["timesteps"] == meta["snapshot_step"] == 1024 and meta["weights_dtype"] == "float16"
    assert meta["evaluation"]["actions"] == "sampled" and meta["evaluation_argmax"]["actions"] == "argmax"
    assert (snapped.training_dir / "MsPacman" / "nature-t2048-at1024.csv").exists()
    final = [load_checkpoint(c.checkpoint, "nature")[0].state_dict() for c in (plain, snapped)]
    assert all(torch.equal(final[0][k], final[1][k]) for k in final[0])
    assert not all(torch.equal(policy.state_dict()[k], final[1][k]) for k in final[1])  # the snapshot is earlier
    again = tiny(tmp_path / "again", timesteps=2048, snapshots=[1024])  # a resumed run passing a step it exported
    again.snapshot_checkpoint(1024).parent.mkdir(parents=True)
    again.snapshot_checkpoint(1024).write_bytes(b"exported before the kill")
    train(again)
    assert again.snapshot_checkpoint(1024).read_bytes() == b"exported before the kill" and again.is_done()


@pytest.mark.parametrize("bad", [[0], [1024], [5000]])
def test_snapshots_outside_the_budget_are_refused(bad):
    with pytest.raises(ValueError, match="snapshots must lie between 0 and the budget"):
        TrainConfig("MsPacman", "nature", timesteps=1024, snapshots=bad)


def test_one_cell_trained_by_hand_exports_into_its_runs_folder_not_the_repository(tmp_path, capsys):
    from barrel_lib.training.checkpoints import MODELS_DIR

    before = sorted(MODELS_DIR.rglob("*"))
    cli.main(["--game", "MsPacman", "--arch", "nature", "--timesteps", "1024", "--eval-episodes", "1", "--save-every", "512",
              "--precision", "float32", "--runs-dir", str(tmp_path / "runs"), "--parked-dir", str(tmp_path / "p")])
    assert (tmp_path / "runs" / "exports" / "models" / "MsPacman" / "nature-t1024.safetensors").exists()
    assert (tmp_path / "runs" / "exports" / "training" / "MsPacman" / "nature-t1024.csv").exists()
    assert sorted(MODELS_DIR.rglob("*")) == before and "give --models-dir data/models to ship it" in capsys.readouterr().out


def test_the_resume_path_loads_no_pickle(tmp_path, monkeypatch):
    """A resume point (a run folder's or a park committed by anyone) is tensors and JSON: resuming calls neither
    ``PPO.load`` (cloudpickle) nor ``torch.load`` without ``weights_only``; Adam's state comes back exactly."""
    import stable_baselines3

    import barrel_lib.training.run as tr  # where train and its callback call save_resume_point

    cfg = tiny(tmp_path, timesteps=2048)
    model_before = {}
    real_save = tr.save_resume_point

    def keep(model, *a, **kw):
        model_before["adam"] = {i: {k: v.clone() for k, v in st.items()} for i, st in model.policy.optimizer.state_dict()["state"].items()}
        return real_save(model, *a, **kw)

    monkeypatch.setattr(tr, "save_resume_point", keep)
    train(cfg)
    cfg.checkpoint.unlink()
    real_torch_load = torch.load

    def safe_only(*a, **kw):
        assert kw.get("weights_only") is True, "torch.load without weights_only on the resume path"
        return real_torch_load(*a, **kw)

    def no_pickle(*a, **kw):
        raise AssertionError("PPO.load on the resume path")

    monkeypatch.setattr(stable_baselines3.PPO, "load", no_pickle)
    monkeypatch.setattr(torch, "load", safe_only)
    loaded = tr.load_resume_point(cfg, make_train_env(cfg.game, cfg.seed, False))
    adam = loaded.policy.optimizer.state_dict()["state"]
    assert loaded.num_timesteps == 2048 and adam.keys() == model_before["adam"].keys()
    assert all(torch.equal(adam[i][k], v) for i, st in model_before["adam"].items() for k, v in st.items())
    assert train(cfg, resume=True) == cfg.checkpoint and cfg.is_done()


def test_an_sb3_zip_resume_point_is_refused_until_converted_explicitly(tmp_path, capsys):
    cfg = tiny(tmp_path, timesteps=2048)
    first = cfg.replace(timesteps=1024, runs_dir=tmp_path / "runs1")
    train(first)  # a run stopped at 1024 steps, its resume point then saved as SB3's zip (as runs saved before)
    model = __import__("barrel_lib.training.resume", fromlist=["load_resume_point"]).load_resume_point(
        first, make_train_env(cfg.game, cfg.seed, False))
    shutil.copytree(first.run_dir, cfg.run_dir)
    (cfg.run_dir / RESUME_FILE).unlink()
    model.save(cfg.run_dir / "latest.zip")
    with pytest.raises(Exception, match=r"SB3 zip \(latest.zip\), which unpickles code.*--convert-zip"):
        train(cfg, resume=True)
    cli.main(["--convert-zip", str(cfg.run_dir)])
    assert "unpickles code from it" in capsys.readouterr().out
    assert (cfg.run_dir / RESUME_FILE).exists() and (cfg.run_dir / "latest.zip.converted").exists()
    policy, meta = load_checkpoint(train(cfg, resume=True), "nature")
    assert meta["timesteps"] == 2048 and [s["end_step"] for s in meta["training"]["segments"]] == [1024, 2048]
