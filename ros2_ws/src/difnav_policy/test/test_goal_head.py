"""The auxiliary goal head: its targets, its loss reaching the instruction path, and that the
paper's model (weight 0) is unchanged."""

import math

import pytest
import torch

from difnav_policy.checkpoint import load_checkpoint, save_checkpoint
from difnav_policy.model import DifNavConfig
from difnav_policy.model.goal_head import GoalHead

from test_model import feature_batch, tiny_policy
from test_train import bag_dir, cache_dir, small_config  # noqa: F401 (fixtures)

torch.set_num_threads(1)


def goal_batch(b=3, seed=0):
    batch = feature_batch(b=b, seed=seed)
    # (forward, left, distance) / 10 m: ahead at 5 m, to the left at 2 m, 0.2 m away (no bearing).
    batch["goal"] = torch.tensor([[0.5, 0.0, 0.5], [0.0, 0.2, 0.2], [0.01, 0.01, 0.02]])[:b]
    return batch


def fit_goal_head(policy, batch, steps=150):
    """The goal loss alone on one batch for a few Adam steps; the head's prediction after them."""
    optimiser = torch.optim.Adam(policy.parameters(), lr=3e-3)
    policy.train()
    for _ in range(steps):
        loss = policy.goal_head.loss(policy.state_encoder.encode(batch), batch[policy.goal_head.target_key])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    policy.eval()
    with torch.no_grad():
        return policy.goal_head(policy.state_encoder.encode(batch))


def test_targets_are_unit_bearings_and_skip_a_goal_too_close():
    bearing, distance, weight = GoalHead.targets(goal_batch()["goal"])
    assert torch.allclose(bearing[0], torch.tensor([1.0, 0.0]))
    assert torch.allclose(bearing[1], torch.tensor([0.0, 1.0]))
    assert weight.tolist() == [1.0, 1.0, 0.0]
    assert torch.allclose(distance, torch.tensor([0.5, 0.2, 0.02]))
    with pytest.raises(ValueError, match="goal must be"):
        GoalHead.targets(torch.zeros(3, 2))


def test_bearing_error_wraps_and_is_nan_without_a_bearing():
    goal = goal_batch()["goal"]
    prediction = torch.tensor([[math.cos(math.radians(170)), math.sin(math.radians(170)), 0.5],
                               [1.0, 0.0, 0.2], [1.0, 0.0, 0.0]])
    err = GoalHead.bearing_error_deg(prediction, goal)
    assert err[0].item() == pytest.approx(170.0, abs=1e-3)
    assert err[1].item() == pytest.approx(90.0, abs=1e-3)
    assert math.isnan(err[2].item())


def test_weight_zero_is_the_papers_model():
    policy = tiny_policy()
    assert policy.goal_head is None
    assert not any(k.startswith("goal_head") for k in policy.state_dict())
    assert set(policy.compute_loss(goal_batch())) == {"loss", "diffusion", "distance"}
    with pytest.raises(ValueError, match="goal_auxiliary_weight"):
        DifNavConfig(goal_auxiliary_weight=-1.0)


def test_goal_loss_is_added_and_trains_the_instruction_path():
    policy = tiny_policy(goal_auxiliary_weight=0.5)
    batch = goal_batch()
    out = policy.compute_loss(batch, generator=torch.Generator().manual_seed(0))
    assert set(out) == {"loss", "diffusion", "distance", "goal"}
    total = out["diffusion"] + policy.config.distance_loss_weight * out["distance"] + 0.5 * out["goal"]
    assert out["loss"].item() == pytest.approx(total.item(), rel=1e-5)
    policy.zero_grad()
    policy.goal_head.loss(policy.state_encoder.encode(batch), batch["goal"]).backward()
    grad = policy.state_encoder.word_proj.weight.grad
    assert grad is not None and grad.abs().sum() > 0  # the goal target reaches the instruction
    no_goal = {k: v for k, v in batch.items() if k != "goal"}
    with pytest.raises(ValueError, match="goal"):
        policy.compute_loss(no_goal)


def test_goal_head_learns_a_goal_that_only_the_instruction_tells():
    """Two samples with the same images and different instructions and goals: only the words can
    tell the bearing, and a few steps of the goal loss alone separate them."""
    torch.manual_seed(0)
    policy = tiny_policy(goal_auxiliary_weight=1.0)
    batch = goal_batch(b=2)
    for key in ("pano_rgb", "pano_depth", "history_geometry", "headings"):
        batch[key] = batch[key][:1].expand_as(batch[key]).clone()
    batch["history_mask"] = torch.ones_like(batch["history_mask"])
    batch["goal"] = torch.tensor([[0.5, 0.0, 0.5], [-0.5, 0.0, 0.5]])  # ahead vs behind
    prediction = fit_goal_head(policy, batch)
    err = GoalHead.bearing_error_deg(prediction, batch["goal"])
    assert err.max().item() < 30.0
    assert torch.allclose(prediction[:, 2], batch["goal"][:, 2], atol=0.1)


def test_checkpoint_round_trip_keeps_the_goal_head(tmp_path):
    policy = tiny_policy(goal_auxiliary_weight=0.5)
    path = save_checkpoint(tmp_path / "goal.pt", policy, {})
    loaded, _ = load_checkpoint(path)
    assert loaded.config.goal_auxiliary_weight == 0.5
    for key, value in policy.state_dict().items():
        assert torch.equal(value, loaded.state_dict()[key]), key


def test_training_logs_the_goal_loss_and_its_held_out_bearing(bag_dir, cache_dir, tmp_path, capsys, monkeypatch):
    import dataclasses
    import json

    from difnav_policy.cli import validation
    from difnav_policy.training.train import train

    config = dataclasses.replace(small_config(), goal_auxiliary_weight=0.5)
    out = tmp_path / "goal.pt"
    train(config, [bag_dir], out, steps=4, batch_size=4, cache_dir=cache_dir, progress=False,
          val_bags=[bag_dir], val_every=2)
    log = json.loads(out.with_name("goal.log.json").read_text())
    assert all("goal" in h for h in log["losses"] if "loss" in h)
    held = [h for h in log["losses"] if "val_loss" in h]
    assert held and all(0.0 <= h["val_goal_bearing_deg"] <= 180.0 for h in held)
    monkeypatch.setenv("DIFNAV_FEATURE_CACHE", str(cache_dir))
    assert validation.main(["--checkpoint", str(out), "--bags", str(bag_dir)]) == 0
    table = capsys.readouterr().out
    assert "| goal head bearing error, first [deg] |" in table and "| goal head distance MAE [m] |" in table
    assert all(0.0 <= h["val_goal_distance_mae_m"] <= 10.0 for h in held)


def test_panorama_instruction_attention_lets_the_views_read_the_words():
    from difnav_policy.model.state_encoder import CrossModalLayer

    plain = tiny_policy()
    assert all(layer.pano_cross is None for layer in plain.state_encoder.cross_layers)
    policy = tiny_policy(panorama_instruction_attention=True)
    assert all(isinstance(layer, CrossModalLayer) and layer.pano_cross is not None
               for layer in policy.state_encoder.cross_layers)
    batch = goal_batch()
    policy.zero_grad()
    policy.compute_loss(batch, generator=torch.Generator().manual_seed(0))["loss"].backward()
    assert policy.state_encoder.cross_layers[0].pano_cross.in_proj_weight.grad.abs().sum() > 0
    # the paper's model keeps its state_dict (bundled checkpoints load)
    assert not any("pano_cross" in k for k in plain.state_dict())
