"""Checkpoint round trip and clear errors for bad files."""

import pytest
import torch

from difnav_policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from difnav_policy.model import DifNavConfig, DifNavPolicy
from test_model import TINY, feature_batch

torch.set_num_threads(1)


@pytest.fixture()
def saved(tmp_path):
    torch.manual_seed(0)
    policy = DifNavPolicy(DifNavConfig(**TINY, sample_selection="random"))
    policy.set_action_stats(torch.tensor([[-0.1, -0.6]]), torch.tensor([[0.6, 0.6]]))
    path = save_checkpoint(tmp_path / "run" / "policy.pt", policy, {"epoch": 3, "optimizer": {"lr": 1e-4}})
    return policy, path


def test_round_trip_gives_equal_outputs(saved):
    policy, path = saved
    loaded, extra = load_checkpoint(path)
    assert extra["epoch"] == 3 and extra["optimizer"] == {"lr": 1e-4}
    assert extra["versions"]["torch"] == torch.__version__
    assert loaded.config == policy.config
    assert torch.equal(loaded.action_min, policy.action_min) and torch.equal(loaded.action_max, policy.action_max)
    batch = feature_batch()
    a = policy.act(batch, generator=torch.Generator().manual_seed(5))
    b = loaded.act(batch, generator=torch.Generator().manual_seed(5))
    assert torch.equal(a.samples, b.samples) and torch.equal(a.chosen, b.chosen)
    assert torch.equal(a.stop_score, b.stop_score)
    state = torch.load(path, weights_only=True)["state_dict"]
    assert not any("_conv_stem" in k or "embeddings.word_embeddings" in k for k in state)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(CheckpointError, match="bad.pt: not a readable"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a DifNav checkpoint"):
        load_checkpoint(other)


def _rewrite(path, change):
    payload = torch.load(path, weights_only=True)
    change(payload)
    torch.save(payload, path)


def test_incompatible_checkpoints(saved):
    _, path = saved
    _rewrite(path, lambda p: p.update(format_version=99))
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(path)
    _rewrite(path, lambda p: p.update(format_version=1))
    _rewrite(path, lambda p: p["config"].update(stop_mode="never"))
    with pytest.raises(CheckpointError, match="incompatible config.*stop_mode"):
        load_checkpoint(path)
    _rewrite(path, lambda p: p["config"].update(stop_mode="distance", hidden_size=32))
    with pytest.raises(CheckpointError, match="shape mismatch"):
        load_checkpoint(path)
    _rewrite(path, lambda p: (p["config"].update(hidden_size=64), p["state_dict"].pop("action_min")))
    with pytest.raises(CheckpointError, match="missing .*action_min"):
        load_checkpoint(path)


def test_the_observation_a_checkpoint_expects(saved):
    from difnav_policy.checkpoint import observation_spec, read_checkpoint_observation
    from difnav_common.observation import DEFAULT_SPEC

    policy, path = saved
    spec = read_checkpoint_observation(path)
    config = policy.config
    assert spec == observation_spec(config)
    assert (spec.num_views, spec.hw, spec.max_depth) == (config.num_views, config.rgb_hw,
                                                         config.max_depth)
    assert spec.hfov == DEFAULT_SPEC.hfov  # not in the config: the simulator's default
    other = observation_spec(DifNavConfig(**{**TINY, "num_views": 6, "rgb_hw": (32, 48),
                                             "max_depth": 5.0}))
    assert (other.num_views, other.height, other.width, other.max_depth) == (6, 32, 48, 5.0)
