"""Checkpoints across the split: the product's shim retires exactly ResearchConfig's fields at
their defaults; a research checkpoint (written now, or before the split) loads here and is
refused by the product; the bundled checkpoint acts the same as either policy class."""

import json
from pathlib import Path

import pytest
import torch

from difnav_policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from difnav_policy.legacy_config import RESEARCH_VALUES, RETIRED
from difnav_policy.resources import default_checkpoint_path
from research.extension import RESEARCH_FIELDS, ResearchConfig, ResearchPolicy, load_research_checkpoint
from research.extension import research_defaults

from research.tests.helpers import research_config
from test_model import feature_batch

BUNDLED = json.loads((Path(__file__).resolve().parents[2] / "ros2_ws/src/difnav_policy/test/bundled_configs.json")
                     .read_text())
TINY = dict(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16, hidden_size=32,
            num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16, distance_mlp=(16,))


def test_the_shim_retires_exactly_the_research_fields_at_their_defaults():
    assert set(RETIRED) == set(RESEARCH_FIELDS)
    assert RETIRED == research_defaults()
    for key, values in RESEARCH_VALUES.items():
        assert set(values) <= set(ResearchConfig.choices()[key])


@pytest.mark.parametrize("commit", sorted(BUNDLED))
def test_every_bundled_config_reads_as_a_research_config(commit):
    config = ResearchConfig.from_stored(BUNDLED[commit]["config"])
    assert {k: getattr(config, k) for k in RESEARCH_FIELDS} == research_defaults()


@pytest.mark.parametrize("lever", [{"goal_auxiliary_weight": 0.5, "goal_head_kind": "view_pointer"},
                                   {"privileged_goal": True, "privileged_goal_point": "stated"},
                                   {"stop_mode": "within_radius"}])
def test_a_research_checkpoint_loads_here_and_not_in_the_product(lever, tmp_path):
    torch.manual_seed(0)
    policy = ResearchPolicy(ResearchConfig(**TINY, **lever))
    path = save_checkpoint(tmp_path / "research.pt", policy)
    with pytest.raises(CheckpointError, match="research"):
        load_checkpoint(path)
    loaded, _ = load_research_checkpoint(path)
    assert loaded.config == policy.config
    for key, value in policy.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    # as the version before the split wrote it: the same keys, and the removed empty "extra"
    payload = torch.load(path, weights_only=True)
    payload["config"] = {**payload["config"], "extra": {}}
    torch.save(payload, path)
    assert load_research_checkpoint(path)[0].config == policy.config


def test_the_bundled_checkpoint_acts_the_same_as_either_policy_class():
    product, _ = load_checkpoint(default_checkpoint_path())
    research, _ = load_research_checkpoint(default_checkpoint_path())
    assert research.config == research_config(product.config)
    batch = feature_batch(b=2, v=12, depth_size=32)
    batch["progress"] = torch.rand(2, 2, generator=torch.Generator().manual_seed(0))
    outs = [p.act(batch, num_samples=3, generator=torch.Generator().manual_seed(0)) for p in (product, research)]
    torch.testing.assert_close(outs[0].samples, outs[1].samples, rtol=0, atol=0)
    torch.testing.assert_close(outs[0].stop_score, outs[1].stop_score, rtol=0, atol=0)
    assert torch.equal(outs[1].distance_head_stop, outs[1].stop)
