"""The checkpoints shipped in data/models: each was trained as its queue cell says, replays its sidecar's
evaluation and beats random play."""

import pytest
from sampling import replayed

from barrel_lib.core.provenance import git_commit

from barrel_lib.training.checkpoints import MODELS_DIR, checkpoint_path, load_model
from barrel_lib.method.evaluation import Games, evaluate, play, random_actions, standard_errors_apart
from barrel_lib.training.queue import cells
from barrel_lib.training.config import sidecar_mismatches

SHIPPED = sorted(MODELS_DIR.glob("*/*.safetensors"))
CELLS = {c.checkpoint: c for c in cells()}
SNAPSHOTS = {c.snapshot_checkpoint(step): c for c in cells() for step in c.snapshots}  # a run's state on the way


# Replaying an agent's evaluation games takes 10-35 s on a 2-core machine, and the shipped agents grow with the
# queue (10M-step cells, seeds, snapshots): `make test` replays REPLAYED per game, drawn anew for each commit
# (seeded by its hash, so a failure comes back on that commit); BARREL_REPLAY_ALL=1 replays every shipped agent.
# Every agent's identity and training protocol is checked below regardless.
REPLAYED = 2


def replay_sample(shipped, seed: str, per_game: int = REPLAYED):
    games = sorted({p.parent.name for p in shipped})
    return sorted(p for g in games for p in replayed([p for p in shipped if p.parent.name == g], per_game, f"{seed}/{g}"))


def test_the_replay_sample_covers_every_game_and_changes_with_the_commit():
    sample = replay_sample(SHIPPED, git_commit())
    assert {p.parent.name for p in sample} == {p.parent.name for p in SHIPPED} and len(sample) <= REPLAYED * 3
    draws = {tuple(replay_sample(SHIPPED, f"commit {i}")) for i in range(20)}
    assert len(draws) > 1 and set().union(*draws) == set(SHIPPED)  # over commits, every agent is replayed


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


@pytest.mark.parametrize("path", replay_sample(SHIPPED, git_commit()), ids=lambda p: f"{p.parent.name}-{p.stem}")
def test_shipped_model_replays_its_evaluation_and_beats_random(path):
    game, regime = path.parent.name, path.stem
    policy, meta = load_model(game, regime)
    shipped = meta["evaluation"]
    games = Games.from_record(game, shipped)  # the games it was evaluated on, FIRE adapter or not
    again = evaluate(policy, games, deterministic=shipped["actions"] == "argmax")
    rand = play(random_actions(meta["n_actions"], games.seed), games)
    assert standard_errors_apart(again["scores"], shipped["scores"]) < 3, (again["scores"], shipped["scores"])
    assert again["mean"] > rand.mean() and standard_errors_apart(again["scores"], rand) > 3, (again["scores"], rand)
