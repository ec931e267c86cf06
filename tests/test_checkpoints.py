import json

import pytest
import torch
from safetensors.torch import load_file

from barrel_lib.method.models import build_policy
from barrel_lib.training.checkpoints import CheckpointError, checkpoint_path, load_checkpoint, load_model, read_sidecar, save_checkpoint

META = {"game": "Breakout", "architecture": "bam", "regime": "bam", "env_id": "BreakoutNoFrameskip-v4",
        "timesteps": 0, "seed": 0, "hyperparameters": {}}


def test_round_trip_is_bit_for_bit(tmp_path, bam_policy):
    path = save_checkpoint(bam_policy, tmp_path / "Breakout" / "bam.safetensors", META)
    loaded, meta = load_checkpoint(path, "bam")
    for (k, a), (k2, b) in zip(bam_policy.state_dict().items(), loaded.state_dict().items()):
        assert k == k2 and torch.equal(a, b)
    assert meta["n_actions"] == 4 and len(meta["sha256"]) == 64
    assert {"torch", "stable-baselines3", "foolbox"} <= set(meta["package_versions"])
    x = torch.rand(2, 4, 84, 84) * 255
    with torch.no_grad():
        torch.testing.assert_close(loaded.get_distribution(x).distribution.logits,
                                   bam_policy.get_distribution(x).distribution.logits)
    assert set(load_file(str(path))) == {k for k in bam_policy.state_dict() if k.startswith(("features_extractor", "action_net", "value_net"))}


def test_a_float16_checkpoint_loads_as_exactly_the_rounded_policy_an_export_evaluates(tmp_path):
    import copy

    from barrel_lib.training.checkpoints import SHIP_WEIGHTS, round_weights

    policy = build_policy("bam", 9)
    rounded = round_weights(copy.deepcopy(policy))
    moved = [not torch.equal(a, b) for a, b in zip(policy.state_dict().values(), rounded.state_dict().values())]
    assert any(moved)  # float32 weights that float16 cannot hold were rounded
    for a, b in zip(policy.state_dict().values(), rounded.state_dict().values()):
        assert b.dtype == torch.float32 and torch.allclose(a, b, rtol=1e-3, atol=1e-7)
    path = save_checkpoint(rounded, tmp_path / "m.safetensors", META | {"architecture": "bam"}, SHIP_WEIGHTS)
    assert {v.dtype for v in load_file(str(path)).values()} == {torch.float16}
    assert path.stat().st_size < 0.55 * save_checkpoint(policy, tmp_path / "f.safetensors", META).stat().st_size
    loaded, meta = load_checkpoint(path, "bam")
    assert meta["weights_dtype"] == "float16" and read_sidecar(tmp_path / "f.safetensors")["weights_dtype"] == "float32"
    for a, b in zip(rounded.state_dict().values(), loaded.state_dict().values()):
        assert b.dtype == torch.float32 and torch.equal(a, b)  # bit for bit what the export evaluated


def test_corrupted_checkpoint_is_refused(tmp_path, bam_policy):
    path = save_checkpoint(bam_policy, tmp_path / "m.safetensors", META)
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupted"):
        load_checkpoint(path)


def test_architecture_mismatch_is_refused(tmp_path, bam_policy):
    path = save_checkpoint(bam_policy, tmp_path / "m.safetensors", META)
    with pytest.raises(CheckpointError, match="'bam', not 'nature'"):
        load_checkpoint(path, "nature")
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["architecture"] = "nature"
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError):
        load_checkpoint(path)  # checksum still fine, weights do not fit


def test_missing_checkpoint_names_file_and_training_command(tmp_path):
    with pytest.raises(CheckpointError, match=r"SpaceInvaders/nature_adv.safetensors.*python -m barrel_lib.train --game SpaceInvaders --arch nature --adv"):
        load_model("SpaceInvaders", "nature_adv", root=tmp_path)


def test_layout_and_bad_names():
    assert checkpoint_path("MsPacman", "bam_adv").parts[-3:] == ("models", "MsPacman", "bam_adv.safetensors")
    with pytest.raises(ValueError, match="nature, bam, nature_adv, bam_adv"):
        checkpoint_path("MsPacman", "bam-adv")
    with pytest.raises(ValueError, match="Breakout, MsPacman, SpaceInvaders"):
        checkpoint_path("Pong", "bam")


def test_build_policy_matches_sb3_cnn_policy_layout():
    assert sum(p.numel() for p in build_policy("nature", 4).parameters()) == 1_686_693


def test_every_cell_name_maps_back_to_its_checkpoint_and_training_command():
    from barrel_lib.training.checkpoints import checkpoint_path, train_command
    from barrel_lib.training.queue import cells
    from barrel_lib.training.config import TrainConfig

    extra = [TrainConfig(game="Breakout", arch="nature", seed=2, timesteps=10_000_000)]
    for cfg in cells() + extra:
        assert train_command(cfg.game, cfg.name) == cfg.command()
        assert checkpoint_path(cfg.game, cfg.name, cfg.models_dir) == cfg.checkpoint


def test_unknown_regime_suffix_is_refused_with_the_valid_ones():
    import pytest as _pytest

    from barrel_lib.training.checkpoints import check_regime

    with _pytest.raises(ValueError, match="-bamproduct"):
        check_regime("bam_adv-bamsum")


def test_an_edited_identity_in_the_sidecar_is_refused_though_the_weights_are_intact(tmp_path, bam_policy):
    """Adding ``"bam_form": "product"`` to a sum-form agent's sidecar would load its weights as the other
    architecture without a word; the sidecar's digest covers its identity with the weights' sha256."""
    path = save_checkpoint(bam_policy, tmp_path / "m.safetensors", META)
    meta = json.loads(path.with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps({**meta, "bam_form": "product"}))
    with pytest.raises(CheckpointError, match="was edited: its identity"):
        load_checkpoint(path, "bam")
    path.with_suffix(".json").write_text(json.dumps({k: v for k, v in meta.items() if k != "digest"}))
    with pytest.raises(CheckpointError, match="has no digest"):
        load_checkpoint(path, "bam")


def test_weights_and_sidecar_are_renamed_into_place_sidecar_last(tmp_path, bam_policy, monkeypatch):
    """A kill between the two renames leaves new weights beside the old sidecar, which then calls them corrupted
    (never a sidecar vouching for weights it was not written for); nothing is written in place."""
    import pathlib

    path = save_checkpoint(bam_policy, tmp_path / "m.safetensors", META)
    old_meta = read_sidecar(path)
    renamed = []
    real = pathlib.Path.replace

    def replace(self, target):
        renamed.append(pathlib.Path(target).name)
        if len(renamed) == 2:
            raise KeyboardInterrupt("killed between the renames")
        return real(self, target)

    monkeypatch.setattr(pathlib.Path, "replace", replace)
    torch.nn.init.zeros_(bam_policy.action_net.weight)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(bam_policy, path, META | {"timesteps": 5})
    monkeypatch.undo()
    assert renamed == ["m.safetensors", "m.json"] and read_sidecar(path) == old_meta
    with pytest.raises(CheckpointError, match="corrupted"):
        load_checkpoint(path, "bam")


def test_every_shipped_sidecar_is_sealed():
    from barrel_lib.training.checkpoints import MODELS_DIR, verify_checkpoint

    for path in sorted(MODELS_DIR.glob("*/*.safetensors")):
        assert "digest" in verify_checkpoint(path)
