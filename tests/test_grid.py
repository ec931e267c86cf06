"""The Ray grid: declared once, the queue's cells, idempotent, and a killed task resumes where it was."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from barrel_lib.training.checkpoints import load_checkpoint
from barrel_lib.grid import load_grid
from barrel_lib.training.queue import cells


def write_grid(tmp_path, extra=""):
    path = tmp_path / "grid.toml"
    path.write_text(f"""
[train]
games = ["MsPacman", "Breakout"]
regimes = ["nature"]
timesteps = 2048
cpus_per_task = 1
max_retries = 2
[train.options]
save_every = 512
eval_episodes = 1
runs_dir = "runs"
models_dir = "models"
training_dir = "training"
parked_dir = "partial"
[profiles.long]
timesteps = 10_000_000
seeds = [0, 1]
{extra}""")
    return path


def test_the_repository_grid_trains_the_registrys_cells_in_the_queues_order_and_the_zoo_profile_is_a_product():
    from barrel_lib.core.registry import TRAINING

    grid = load_grid()
    assert not grid.product and len(grid.train_cells()) == len(TRAINING)
    assert [(c.game, c.name) for c in grid.train_cells()] == [(c.game, c.name) for c in cells()]  # one list, one order
    assert {c.save_every for c in grid.train_cells()} == {20_000}  # the file's options on every cell
    zoo = load_grid(profile="zoo").train_cells()
    assert len(zoo) == 36 and {c.timesteps for c in zoo} == {10_000_000} and {c.seed for c in zoo} == {0, 1, 2}
    from barrel_lib.analysis.tables import Budget

    assert grid.budget() == Budget() and grid.evaluation() == (["sampled", "argmax"], 0.05, [0.01, 0.05, 0.1, 0.5])


@pytest.mark.parametrize("extra,match", [("[evaluate]\nepisode = 3", "unknown keys"),
                                         ("[profiles.x]\nregimes = ['bam_ad']", "unknown regime")])
def test_bad_grid_files_say_what_is_wrong(tmp_path, extra, match):
    path = write_grid(tmp_path, extra)
    with pytest.raises(ValueError, match=match):
        load_grid(path, "x" if "profiles.x" in extra else None)
    with pytest.raises(ValueError, match="unknown profile 'nope'"):
        load_grid(write_grid(tmp_path), "nope")


def test_folders_are_relative_to_the_grid_file(tmp_path):
    cfg = load_grid(write_grid(tmp_path)).train_cells()[0]
    assert cfg.runs_dir == tmp_path / "runs" and cfg.models_dir == tmp_path / "models"


def test_a_killed_task_is_retried_and_resumes_and_a_second_run_trains_nothing(tmp_path):
    path = write_grid(tmp_path)
    args = [sys.executable, "-m", "barrel_lib.grid", "train", "--config", str(path), "--num-cpus", "2"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = tmp_path / "runs" / "MsPacman" / "nature-t2048"
    deadline = time.time() + 600
    while not (run / "latest.json").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert (run / "latest.json").exists(), "the task never saved a resume point"
    killed_at = json.loads((run / "latest.json").read_text())["num_timesteps"]
    os.kill(int((run / "grid-worker.pid").read_text()), signal.SIGKILL)  # the worker dies mid-training
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-3000:]
    models = tmp_path / "models"
    for game in ("MsPacman", "Breakout"):
        _, meta = load_checkpoint(models / game / "nature-t2048.safetensors")
        assert meta["timesteps"] >= 2048
    segments = load_checkpoint(models / "MsPacman" / "nature-t2048.safetensors")[1]["training"]["segments"]
    assert len(segments) >= 2 and 0 < segments[-1]["start_step"] <= 2048  # resumed, not restarted from 0
    assert segments[0]["start_step"] == 0 and all(a["end_step"] == b["start_step"] for a, b in zip(segments, segments[1:]))
    assert segments[-1]["start_step"] >= killed_at  # from the resume point the killed worker left (or a later one)
    stamps = {p: p.stat().st_mtime for p in models.glob("*/*.safetensors")}
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "2 done already" in again.stdout, again.stdout[-2000:]
    assert {p: p.stat().st_mtime for p in models.glob("*/*.safetensors")} == stamps  # nothing trained twice


def test_evaluate_computes_the_book_cells_of_a_shipped_checkpoint_once(tmp_path):
    from barrel_lib.grid import Grid, run_evaluate

    grid = Grid(games=["MsPacman"], regimes=["bam_adv"], episodes=1, actions=["sampled"], defense_eps=[0.1],
                max_states=8, max_steps=60, attacked_max_steps=3, cpus_per_task=1, results_dir=str(tmp_path))
    done = run_evaluate(grid, num_cpus=2)
    assert len(done) == 4  # clean, attacked, attacked + recovery, one defense cell
    cells = sorted(tmp_path.glob("cells/*/MsPacman/*.json"))
    assert len(cells) == 4 and all(json.loads(c.read_text())["key"]["sha256"] for c in cells)
    stamps = {c: c.stat().st_mtime for c in cells}
    run_evaluate(grid, num_cpus=2)
    assert {c: c.stat().st_mtime for c in cells} == stamps  # found in the cache, not computed again


def test_evaluate_refuses_a_grid_that_trains_elsewhere(tmp_path):
    from barrel_lib.grid import run_evaluate

    with pytest.raises(ValueError, match="shipped checkpoints"):
        run_evaluate(load_grid(write_grid(tmp_path)))
