"""scripts/bundle_checkpoint.py: the bundled copy drops the trainer state and writes the chosen
stop threshold and samples per decision into the config; wrong values, and checkpoints the
product cannot load, are refused."""

import importlib.util
from pathlib import Path

import pytest
import torch

from difnav_policy.checkpoint import load_checkpoint, save_checkpoint
from difnav_policy.model.config import DifNavConfig
from difnav_policy.model.policy import DifNavPolicy

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bundle_checkpoint.py"


def bundle_main():
    spec = importlib.util.spec_from_file_location("bundle_checkpoint", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_bundling_keeps_the_weights_and_sets_the_chosen_settings(tmp_path):
    config = DifNavConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                          hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                          distance_mlp=(16,))
    policy = DifNavPolicy(config)
    source = save_checkpoint(tmp_path / "run.pt", policy, {"train_state": {"step": 3}})
    out = tmp_path / "bundled.pt"
    main = bundle_main()
    assert main([str(source), "--stop-threshold", "0.12", "--num-samples", "32", "--out", str(out)]) == 0
    bundled, extra = load_checkpoint(out)
    assert bundled.config.stop_threshold == 0.12 and bundled.config.num_samples == 32
    assert "train_state" not in extra and extra["source"] == "run.pt"
    for key, value in policy.state_dict().items():
        torch.testing.assert_close(bundled.state_dict()[key], value)
    for bad in (["--num-samples", "0"], ["--stop-threshold", "1.5"]):
        with pytest.raises(SystemExit):
            main([str(source), "--out", str(tmp_path / "bad.pt"), *bad])
    assert not (tmp_path / "bad.pt").exists()


def test_a_checkpoint_of_a_research_lever_is_not_bundled(tmp_path):
    source = save_checkpoint(tmp_path / "run.pt", DifNavPolicy(DifNavConfig(
        rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16, hidden_size=32, num_heads=2,
        down_dims=(16, 32), diffusion_step_embed_dim=16, distance_mlp=(16,))), {})
    payload = torch.load(source, weights_only=True)
    payload["config"] = {**payload["config"], "stop_consecutive": 2}  # a research lever, as stored before
    torch.save(payload, source)
    with pytest.raises(SystemExit):
        bundle_main()([str(source), "--out", str(tmp_path / "bad.pt")])
    assert not (tmp_path / "bad.pt").exists()


def test_fp16_bundle_is_half_the_size_and_loads_as_float32(tmp_path):
    config = DifNavConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                          hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                          distance_mlp=(16,))
    policy = DifNavPolicy(config)
    source = save_checkpoint(tmp_path / "run.pt", policy, {})
    full, half = tmp_path / "full.pt", tmp_path / "half.pt"
    main = bundle_main()
    assert main([str(source), "--out", str(full)]) == 0
    assert main([str(source), "--fp16", "--out", str(half)]) == 0
    assert half.stat().st_size < 0.6 * full.stat().st_size
    bundled, extra = load_checkpoint(half)
    assert extra["stored_dtype"] == "float16"
    for key, value in policy.state_dict().items():
        loaded = bundled.state_dict()[key]
        assert loaded.dtype == value.dtype
        if value.is_floating_point():
            torch.testing.assert_close(loaded, value, rtol=2e-3, atol=1e-4)
