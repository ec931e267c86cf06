"""The checkpoints shipped in data/models: each was trained as its queue cell says, replays its sidecar's
evaluation and beats random play."""

import pytest

from barrel_lib.training.checkpoints import MODELS_DIR, checkpoint_path, load_model
from barrel_lib.method.evaluation import Games, evaluate, play, random_actions, standard_errors_apart
from barrel_lib.training.queue import cells
from barrel_lib.training.config import sidecar_mismatches

SHIPPED = sorted(MODELS_DIR.glob("*/*.safetensors"))
CELLS = {c.checkpoint: c for c in cells()}
SNAPSHOTS = {c.snapshot_checkpoint(step): c for c in cells() for step in c.snapshots}  # a run's state on the way


def test_the_model_the_defense_tables_rest_on_is_shipped():
    assert checkpoint_path("MsPacman", "bam_adv") in SHIPPED


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}-{p.stem}")
def test_shipped_model_was_trained_as_its_queue_cell(path):
    """Or it is shipped until its cell is trained again: then it differs in the env protocol alone (the
    Breakout agent trained before the FIRE adapter) and the queue does not count the cell as done."""
    if path in SNAPSHOTS:  # exported on the way by its cell's run: it differs from the cell in its budget alone
        _, meta = load_model(path.parent.name, path.stem)
        cell = SNAPSHOTS[path]
        assert meta["snapshot_of"] == cell.name and meta["timesteps"] >= meta["snapshot_step"] == int(path.stem.rsplit("-at")[1])
        assert [d.split(":")[0] for d in sidecar_mismatches(cell, meta)] == ["timesteps"]
        return
    assert path in CELLS, f"{path} is no cell of the queue (barrel_lib.core.registry.TRAINING)"
    _, meta = load_model(path.parent.name, path.stem)
    differs = sidecar_mismatches(CELLS[path], meta)
    assert all(d.startswith("fire_after_life_loss:") for d in differs), differs
    assert CELLS[path].is_done() == (not differs)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}-{p.stem}")
def test_shipped_model_replays_its_evaluation_and_beats_random(path):
    game, regime = path.parent.name, path.stem
    policy, meta = load_model(game, regime)
    shipped = meta["evaluation"]
    games = Games.from_record(game, shipped)  # the games it was evaluated on, FIRE adapter or not
    again = evaluate(policy, games, deterministic=shipped["actions"] == "argmax")
    rand = play(random_actions(meta["n_actions"], games.seed), games)
    assert standard_errors_apart(again["scores"], shipped["scores"]) < 3, (again["scores"], shipped["scores"])
    assert again["mean"] > rand.mean() and standard_errors_apart(again["scores"], rand) > 3, (again["scores"], rand)
