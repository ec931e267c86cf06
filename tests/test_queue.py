"""The training queue: order, is-it-done, resume, one queue at a time, bf16 runs deferred on CPUs without bf16."""

import json
import shutil

import pytest

import barrel_lib.training.queue as q
import barrel_lib.training.resume as resume
from barrel_lib import train as cli
from barrel_lib.training.checkpoints import load_checkpoint
from barrel_lib.training.resume import PrecisionUnavailable
from barrel_lib.training.locks import RunLocked, exclusive
from barrel_lib.training.run import train


def folders(tmp_path):
    return dict(runs_dir=tmp_path / "runs", models_dir=tmp_path / "models", training_dir=tmp_path / "training",
                parked_dir=tmp_path / "partial", eval_episodes=1, save_every=512, adv_steps=2)


def test_the_queue_holds_the_twelve_cells_of_the_paper_once_each_in_the_issue_order():
    names = [(c.game, c.name) for c in q.cells()]
    assert len(set(names)) == len(names)
    paper = [(c.game, c.regime) for c in q.cells() if c.name == c.regime]
    assert len(set(paper)) == 12 and len(paper) == 12
    assert names[12] == ("MsPacman", "bam_adv-bamproduct")  # beyond the paper, after its twelve
    # then the paper-strength cells (issue 35), in its order
    assert names[13:] == [("MsPacman", "bam_adv-t10000000"), ("MsPacman", "nature_adv-t10000000"),
                          ("MsPacman", "bam_adv-seed1"), ("MsPacman", "bam_adv-seed2"),
                          ("SpaceInvaders", "bam_adv-t10000000"), ("MsPacman", "nature-t10000000"),
                          ("MsPacman", "bam-t10000000"), ("Breakout", "bam_adv-t10000000")]
    assert q.cells()[13].snapshots == (2_000_000, 4_000_000, 6_000_000, 8_000_000)
    assert names[:4] == [("MsPacman", "bam_adv"), ("MsPacman", "nature_adv"), ("MsPacman", "nature"), ("MsPacman", "bam")]
    # then Table 3's agent on the other two games, Breakout's other three (its nature trained again with the
    # FIRE adapter), and SpaceInvaders' three
    assert names[4:6] == [("SpaceInvaders", "bam_adv"), ("Breakout", "bam_adv")]
    assert [g for g, _ in names[6:12]] == ["Breakout"] * 3 + ["SpaceInvaders"] * 3


def test_a_shipped_agent_trained_without_the_fire_adapter_is_not_done_and_says_what_it_replaces(tmp_path, monkeypatch):
    """The handed-over Breakout nature (no FIRE after a life loss) stays shipped but its cell trains again."""
    monkeypatch.setattr(q, "QUEUE", [dict(game="Breakout", arch="nature", adversarial=False)])
    kw = dict(timesteps=1024, **folders(tmp_path))
    old = q.cells(**kw)[0].replace(fire=False)
    train(old.replace(runs_dir=tmp_path / "old"))  # exported as Breakout/nature-t1024-nofire
    cfg = q.cells(**kw)[0]
    assert cfg.fire and cfg.name == "nature-t1024" and old.name == "nature-t1024-nofire"
    shutil.copy(old.checkpoint, cfg.checkpoint)
    shutil.copy(old.checkpoint.with_suffix(".json"), cfg.checkpoint.with_suffix(".json"))
    assert not cfg.is_done()
    state = q.cell_state(cfg)
    assert state.state is q.State.NOT_STARTED and state.replaces == ("fire_after_life_loss: sidecar False, cell True",)
    assert "shipped until retrained (fire_after_life_loss: sidecar False, cell True)" in q.models_readme(**kw)
    assert q.interim_agents(**kw) == [
        "Breakout `nature-t1024` is shipped until its cell is trained again: it differs from the cell in "
        "fire_after_life_loss: sidecar False, cell True. The pages use it meanwhile, playing in the cell's env "
        "(`python -m barrel_lib.train --game Breakout --arch nature --timesteps 1024` retrains it; the queue has it)."]
    assert q.run_queue(**kw) == ["exported Breakout nature-t1024"] and cfg.is_done() and q.interim_agents(**kw) == []


def test_the_queue_trains_each_unfinished_cell_once_and_then_has_nothing_to_do(tmp_path, monkeypatch):
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False),
                                     dict(game="SpaceInvaders", arch="bam", adversarial=False)])
    kw = dict(timesteps=1024, **folders(tmp_path))
    assert [s.state for s in map(q.cell_state, q.cells(**kw))] == [q.State.NOT_STARTED, q.State.NOT_STARTED]
    assert q.run_queue(**kw) == ["exported MsPacman nature-t1024", "exported SpaceInvaders bam-t1024"]
    assert all(c.is_done() for c in q.cells(**kw))
    assert q.run_queue(**kw) == []
    table = q.status(**kw)
    assert table.count("done") == 2 and "steps/s" in table


def partial_cell(tmp_path, monkeypatch):
    """A one-cell queue (MsPacman nature, budget 2048) whose run folder holds a run stopped at 1024 steps."""
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False)])
    kw = dict(timesteps=2048, **folders(tmp_path))
    cfg = q.cells(**kw)[0]
    train(cfg.replace(timesteps=1024, runs_dir=tmp_path / "early"))
    shutil.copytree(tmp_path / "early" / "MsPacman" / "nature-t1024", cfg.run_dir)
    return kw, cfg


def test_the_queue_resumes_a_partial_cell_where_it_stopped(tmp_path, monkeypatch):
    kw, cfg = partial_cell(tmp_path, monkeypatch)
    assert q.cell_state(cfg).state is q.State.PARTIAL and q.cell_state(cfg).steps == 1024
    q.run_queue(**kw)
    _, meta = load_checkpoint(cfg.checkpoint, "nature")
    assert meta["timesteps"] == 2048 and meta["training"]["segments"][-1]["start_step"] == 1024


def test_a_second_queue_refuses_to_start(tmp_path):
    kw = folders(tmp_path)
    with exclusive(tmp_path / "runs" / ".queue.lock", "the training queue"):
        with pytest.raises(RunLocked, match="the training queue is already running"):
            q.run_queue(**kw)


def test_a_bf16_run_goes_on_in_float32_on_a_cpu_without_bf16_and_the_switch_is_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False)])
    kw = dict(timesteps=2048, **folders(tmp_path))
    first = q.cells(**kw)[0]
    train(first.replace(timesteps=1024, precision="bfloat16", runs_dir=tmp_path / "early"))
    shutil.copytree(tmp_path / "early" / "MsPacman" / "nature-t1024", first.run_dir)
    assert q.cell_state(first).precision == "bfloat16"
    monkeypatch.setattr(resume, "cpu_has_bf16", lambda flags=None: False)
    with pytest.raises(PrecisionUnavailable, match="--precision float32"):  # asked for bf16 explicitly: refused
        train(first.replace(precision="bfloat16"), resume=True)
    assert q.run_queue(**kw) == ["exported MsPacman nature-t2048"]  # auto: goes on in float32
    _, meta = load_checkpoint(first.checkpoint, "nature")
    assert [s["precision"] for s in meta["training"]["segments"]] == ["bfloat16", "float32"]
    assert meta["precision"] == "float32"


def test_the_cli_prints_the_queue_and_asks_for_a_cell(tmp_path, capsys):
    cli.main(["--status", "--runs-dir", str(tmp_path / "runs"), "--models-dir", str(tmp_path / "m"),
              "--parked-dir", str(tmp_path / "p")])
    out = capsys.readouterr().out
    assert out.count("not started") == len(q.QUEUE) and "SpaceInvaders nature_adv" in out
    with pytest.raises(SystemExit, match="--game and --arch"):
        cli.main([])
    with pytest.raises(SystemExit):
        cli.main(["--game", "MsPacman", "--arch", "bam", "--precision", "fp16"])


def test_the_models_readme_lists_every_cell_with_its_state_and_command(tmp_path, monkeypatch):
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False),
                                     dict(game="SpaceInvaders", arch="bam", adversarial=True)])
    kw = dict(timesteps=1024, **folders(tmp_path))
    q.run_queue(**kw)
    text = (tmp_path / "models" / "README.md").read_text()
    rows = [l for l in text.splitlines() if l.startswith("| MsPacman") or l.startswith("| SpaceInvaders")]
    assert len(rows) == 2 and all(r.count("|") == 13 for r in rows)
    assert "| done |" in rows[0] and "+-" in rows[0] and "--timesteps 1024" in rows[0]


def test_the_models_readme_says_what_git_holds_of_a_partial_cell_and_a_park_rewrites_it(tmp_path, monkeypatch):
    kw, cfg = partial_cell(tmp_path, monkeypatch)
    row = lambda: next(l for l in q.models_readme(**kw).splitlines() if l.startswith("| MsPacman"))  # noqa: E731
    assert "| partial, not parked (a runs folder outside git) | 1,024 |" in row()
    argv = ["--game", "MsPacman", "--arch", "nature", "--park", "--timesteps", "2048"]
    for k in ("runs_dir", "models_dir", "training_dir", "parked_dir"):
        argv += [f"--{k.replace('_', '-')}", str(kw[k])]
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False, timesteps=2048),
                                     dict(game="MsPacman", arch="bam", adversarial=False)])  # as the queue's lines carry budgets
    cli.main(argv)
    assert f"| partial, parked (`{cfg.parked}`) | 1,024 |" in row()
    written = (tmp_path / "models" / "README.md").read_text()
    assert f"| MsPacman | nature-t2048 | partial, parked (`{cfg.parked}`)" in written
    assert "| MsPacman | bam | not started |" in written  # the park's --timesteps picked its cell, not every cell's budget


def test_a_parked_cell_is_shown_with_the_steps_and_throughput_of_its_park_not_of_this_machines_run(tmp_path):

    cfg = q.cells(**folders(tmp_path))[0]
    for folder, end, seconds in ((cfg.run_dir, 3000, 10.0), (cfg.parked, 2000, 20.0)):
        folder.mkdir(parents=True)
        (folder / "latest.zip").write_bytes(b"")
        seg = {"start_step": 1000, "end_step": end, "seconds": seconds, "precision": "float32", "cpu": f"CPU{end}"}
        (folder / "latest.json").write_text(json.dumps({"num_timesteps": end, "precision": "float32", "segments": [seg]}))
    here = q.cell_state(cfg)
    assert (here.steps, here.steps_per_s, here.cpu) == (3000, 200.0, "CPU3000")  # this machine's runs folder
    text, steps, s = q.committed_state(cfg, here)
    assert text.startswith("partial, parked") and (steps, s.steps_per_s, s.cpu) == (2000, 50.0, "CPU2000")  # git's


def test_the_curves_figure_has_each_parked_cell_up_to_its_park(tmp_path):

    import pandas as pd

    from barrel_lib.report.figures import partial_curves

    kw = dict(parked_dir=tmp_path / "partial", models_dir=tmp_path / "models")
    cfg = next(c for c in q.cells(**kw) if c.game == "Breakout" and c.name == "bam")
    cfg.parked.mkdir(parents=True)
    (cfg.parked / "latest.json").write_text(json.dumps({"num_timesteps": 3000}))
    pd.DataFrame({"timesteps": [1000, 2000, 3000, 4000], "score": [1.0, 2.0, 3.0, 9.0], "length": 1, "wall_time": 0.0}).to_csv(
        cfg.parked / "episodes.csv", index=False)
    assert partial_curves("MsPacman", **kw) == []
    [(name, steps, curve, precision)] = partial_curves("Breakout", **kw)
    assert (name, steps, precision) == ("bam", 3000, "float32") and curve.timesteps.max() == 3000 and curve.games.sum() == 3
    seg = lambda a, b, p: {"start_step": a, "end_step": b, "seconds": 1.0, "precision": p, "cpu": "x"}
    (cfg.parked / "latest.json").write_text(json.dumps({"num_timesteps": 3000, "precision": "float32",
                                                         "segments": [seg(0, 2000, "bfloat16"), seg(2000, 3000, "float32")]}))
    [(_, _, _, precision)] = partial_curves("Breakout", **kw)
    assert precision == "bfloat16, float32 from 2,000"
    from barrel_lib.report.figures import cell_label, switch_note
    assert cell_label("bam") == "BAM-CNN" and cell_label("bam_adv-bamproduct") == "BAM-CNN-Adv., BAM gate: product"
    assert cell_label("nature_adv-seed3-nofire") == "Nature-CNN-Adv., seed 3, nofire"
    assert cell_label("bam_adv-t10000000") == "BAM-CNN-Adv., 10M steps"
    assert cell_label("bam_adv-t10000000-at4000000") == "BAM-CNN-Adv., 10M-step run at 4M steps"
    assert cell_label("bam_adv-seed1-t10000000-at2000000") == "BAM-CNN-Adv., 10M-step run at 2M steps, seed 1"
    assert switch_note(precision) == " (bfloat16, float32 from 2,000)" and switch_note("bfloat16") == ""


def test_a_shipped_experiment_keeps_its_curve_in_the_figure_after_its_park_is_gone(tmp_path):
    """The export deletes a cell's park; a shipped cell beyond the paper's grid (the BAM-form agent) must then be
    drawn from its shipped curve, as the paper's cells are, not vanish from the training-curves page."""

    import matplotlib
    import pandas as pd

    matplotlib.use("Agg")
    from barrel_lib.report.figures import curves_figure, shipped_cells

    kw = dict(models_dir=tmp_path / "models", training_dir=tmp_path / "training", parked_dir=tmp_path / "partial")
    cfg = next(c for c in q.cells(**kw) if c.name == "bam_adv-bamproduct")
    paper_cell = next(c for c in q.cells(**kw) if c.game == cfg.game and c.name == "bam_adv")
    for c in (cfg, paper_cell):
        c.checkpoint.parent.mkdir(parents=True, exist_ok=True)
        c.checkpoint.write_bytes(b"")
        c.checkpoint.with_suffix(".json").write_text(json.dumps({"fire_after_life_loss": False, "precision": "float32"}))
        c.curve.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame({"timesteps": [1000, 2000], "score": [1.0, 2.0], "games": 1}).to_csv(c.curve, index=False)
    assert shipped_cells(**kw) == [(cfg.game, "bam_adv"), (cfg.game, "bam_adv-bamproduct")]
    fig = curves_figure((cfg.game,), **kw)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["RL Zoo PPO (evaluation)", "BAM-CNN-Adv.", "BAM-CNN-Adv., BAM gate: product"]


def test_the_curves_figures_legends_cover_no_curve():
    import matplotlib

    matplotlib.use("Agg")
    from barrel_lib.report.figures import curves_figure

    fig = curves_figure()
    fig.canvas.draw()
    for ax in fig.axes:
        plot, legend = ax.get_window_extent(), ax.get_legend().get_window_extent()
        assert legend.y1 < plot.y0, f"{ax.get_title()}: the legend overlaps the plot ({legend} against {plot})"


def test_on_a_cpu_without_bf16_the_queue_trains_a_bf16_partial_run_last_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=True),
                                     dict(game="SpaceInvaders", arch="bam", adversarial=False)])
    kw = dict(timesteps=2048, **folders(tmp_path))
    bf16_run, fresh = q.cells(**kw)
    bf16_run.run_dir.mkdir(parents=True)
    (bf16_run.run_dir / "latest.json").write_text('{"num_timesteps": 1024, "precision": "bfloat16", "segments": []}')
    (bf16_run.run_dir / "latest.zip").write_bytes(b"")
    names = lambda cfgs: [c.game for c in cfgs]
    assert names(q.machine_order(q.cells(**kw), bf16_here=True)) == ["MsPacman", "SpaceInvaders"]
    assert names(q.machine_order(q.cells(**kw), bf16_here=False)) == ["SpaceInvaders", "MsPacman"]
    asked = q.cells(**{**kw, "precision": "float32"})  # an explicit precision: the run switches, nothing waits
    assert names(q.machine_order(asked, bf16_here=False)) == ["MsPacman", "SpaceInvaders"]
    monkeypatch.setattr(q, "cpu_has_bf16", lambda flags=None: False)
    trained = []
    monkeypatch.setattr(q, "train_cell", lambda cfg: trained.append(cfg.game) or q.CellOutcome(q.Outcome.SKIPPED, "test"))
    assert q.run_queue(**kw) == [f"skipped SpaceInvaders {fresh.name}", f"skipped MsPacman {bf16_run.name}"]
    assert trained == ["SpaceInvaders", "MsPacman"]  # still trained here once nothing else is left
    table = q.status(**kw).splitlines()
    assert "trained last on this CPU" in table[1] and "trained last" not in table[2]
    monkeypatch.setattr(q, "cpu_has_bf16", lambda flags=None: True)
    assert "trained last" not in q.status(**kw)


def test_parking_the_queue_parks_each_unfinished_run_and_says_so_when_there_is_none(tmp_path, monkeypatch, capsys):
    kw, cfg = partial_cell(tmp_path, monkeypatch)
    argv = ["--all", "--park", "--timesteps", "2048"]
    for k in ("runs_dir", "models_dir", "training_dir", "parked_dir"):
        argv += [f"--{k.replace('_', '-')}", str(kw[k])]
    cli.main(argv)
    assert json.loads((cfg.parked / "latest.json").read_text())["num_timesteps"] == 1024
    assert f"wrote {cfg.parked}" in capsys.readouterr().out
    assert "| partial, parked" in (tmp_path / "models" / "README.md").read_text()
    shutil.rmtree(cfg.run_dir)
    cli.main(argv)  # nothing to park: the park stays as it was
    assert "no unfinished queue cell has a resume point" in capsys.readouterr().out and (cfg.parked / "latest.json").exists()


def test_parking_a_cell_with_a_model_option_rewrites_the_models_readme_of_the_whole_queue(tmp_path, monkeypatch):
    """--bam-form names the parked cell's model; the models table of every cell is still written (it raised
    "bam_form applies to --arch bam only" for the Nature-CNN cells), and the queue refuses it with a message."""
    kw = folders(tmp_path)
    monkeypatch.setattr(cli, "park", lambda run_dir, parked, compact=True, base=None: parked)  # the copy itself: tested above
    argv = ["--game", "MsPacman", "--arch", "bam", "--adv", "--bam-form", "product", "--park"]
    for k in ("runs_dir", "models_dir", "training_dir", "parked_dir"):
        argv += [f"--{k.replace('_', '-')}", str(kw[k])]
    cli.main(argv)
    text = (tmp_path / "models" / "README.md").read_text()
    assert "| MsPacman | bam_adv-bamproduct |" in text and "| SpaceInvaders | nature_adv |" in text
    with pytest.raises(SystemExit, match="--bam-form picks one cell's model"):
        cli.main(["--status", "--bam-form", "product"] + argv[argv.index("--runs-dir"):])


def test_experiments_beyond_the_paper_come_after_every_cell_of_its_grid_bf16_waiting_ones_too(tmp_path, monkeypatch):
    """On a CPU without bf16 a bf16 partial run of the paper's grid waits behind the grid's other cells, not behind
    an experiment: the paper's twelve agents come first on every machine."""
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=True),
                                     dict(game="MsPacman", arch="bam", adversarial=True, bam_form="product"),
                                     dict(game="SpaceInvaders", arch="bam", adversarial=False)])
    kw = dict(timesteps=2048, **folders(tmp_path))
    bf16_run = q.cells(**kw)[0]
    bf16_run.run_dir.mkdir(parents=True)
    (bf16_run.run_dir / "latest.json").write_text('{"num_timesteps": 1024, "precision": "bfloat16", "segments": []}')
    (bf16_run.run_dir / "latest.zip").write_bytes(b"")
    names = lambda cfgs: [c.name.split("-")[0] + ("-product" if c.bam_form == "product" else "") for c in cfgs]
    assert [q.beyond_the_paper(c) for c in q.cells(**kw)] == [False, True, False]
    assert names(q.machine_order(q.cells(**kw), bf16_here=False)) == ["bam", "nature_adv", "bam_adv-product"]
    assert names(q.machine_order(q.cells(**kw), bf16_here=True)) == ["nature_adv", "bam", "bam_adv-product"]


def test_a_run_that_switched_precision_says_from_which_step():
    seg = lambda a, b, p: {"start_step": a, "end_step": b, "precision": p}
    switched = [seg(0, 100_000, "bfloat16"), seg(100_000, 220_000, "bfloat16"), seg(220_000, 2_000_000, "float32")]
    assert q.precision_label(switched, "float32") == "bfloat16, float32 from 220,000"
    assert q.precision_label(switched[:2], "bfloat16") == "bfloat16" and q.precision_label(None, "float32") == "float32"
    point = {"num_timesteps": 2_000_000, "precision": "float32", "segments": [{**s, "seconds": 10.0, "cpu": "x"} for s in switched]}
    assert q.last_run(point)["precision"] == "bfloat16, float32 from 220,000"


def test_status_says_corrupted_with_the_fix_and_a_missing_sidecar_is_a_line_not_a_traceback(tmp_path, monkeypatch):
    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="nature", adversarial=False),
                                     dict(game="Breakout", arch="nature", adversarial=False)])
    kw = dict(timesteps=1024, **folders(tmp_path))
    first, second = q.cells(**kw)
    q.run_queue(**kw)
    data = bytearray(first.checkpoint.read_bytes())
    data[-1] ^= 0xFF
    first.checkpoint.write_bytes(bytes(data))
    second.checkpoint.with_suffix(".json").unlink()
    out = q.status(**kw)
    line = next(l for l in out.splitlines() if l.startswith("MsPacman"))
    assert "corrupted" in line and "sha256 does not match" in line and "git checkout" in line
    line = next(l for l in out.splitlines() if l.startswith("Breakout"))
    assert "corrupted" in line and "has no sidecar" in line
    assert not first.is_done() and not second.is_done()
    assert q.run_queue(**kw) == ["skipped MsPacman nature-t1024", "skipped Breakout nature-t1024"]
    skipped = q.train_cell(first)  # the outcome is typed; its reason names the damage and prints after "skipped: "
    assert skipped.outcome is q.Outcome.SKIPPED and "sha256" in skipped.why and str(skipped) == f"skipped: {skipped.why}"


def test_the_models_readme_and_the_status_page_list_each_exported_snapshot_below_its_run(tmp_path, monkeypatch):
    """A cell that keeps snapshots at 1M, 2M and 3M of a 4M budget, with the first two exported: both appear below
    the cell's row, in step order, with their own evaluations and the zoo near their own step; the third does not."""
    import json

    from barrel_lib.report import book
    from barrel_lib.training.reference import zoo_at

    monkeypatch.setattr(q, "QUEUE", [dict(game="MsPacman", arch="bam", adversarial=True, timesteps=4_000_000,
                                          snapshots=(1_000_000, 2_000_000, 3_000_000))])
    kw = folders(tmp_path)
    cfg = q.cells(**kw)[0]
    for step, score in ((2_000_000, 222.0), (1_000_000, 111.0)):
        path = cfg.snapshot_checkpoint(step)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"weights")
        path.with_suffix(".json").write_text(json.dumps({
            "timesteps": step, "snapshot_step": step, "precision": "float32",
            "evaluation": {"mean": score, "std": 1.0}, "evaluation_argmax": {"mean": score / 2, "std": 0.0},
            "training": {"wall_seconds": 3600.0, "last_steps_per_s": 70.0, "last_cpu": "AMD EPYC"}}))
    assert [s for s, _ in q.shipped_snapshots(cfg)] == [1_000_000, 2_000_000]
    lines = q.models_readme(**kw).splitlines()
    rows = [l for l in lines if l.startswith("| MsPacman")]
    assert [r.split(" | ")[1] for r in rows] == [cfg.name, f"{cfg.name}-at1000000", f"{cfg.name}-at2000000"]
    assert f"snapshot of `{cfg.name}` at 1,000,000 | 1,000,000 | float32 | 111.0 +- 1.0 | 55.5 +- 0.0 | " \
           f"{zoo_at('MsPacman', 0.9e6, 1.1e6):.0f} |" in rows[1]
    assert f"| {zoo_at('MsPacman', 3.9e6, 4.1e6):.0f} |" in rows[0]  # the unfinished cell: the zoo at its budget
    assert all(r.count("|") == 13 for r in rows)
    monkeypatch.setattr(book, "cells", lambda: [cfg])
    monkeypatch.setattr(book, "interim_agents", lambda: [])
    page = book.status_page(tmp_path / "status.md").read_text()
    snap = [l for l in page.splitlines() if "-at" in l]
    assert snap == [f"| MsPacman | {cfg.name}-at1000000 | snapshot of `{cfg.name}` at 1,000,000 | 1,000,000 |  | float32 | 111.0 |",
                    f"| MsPacman | {cfg.name}-at2000000 | snapshot of `{cfg.name}` at 2,000,000 | 2,000,000 |  | float32 | 222.0 |"]
