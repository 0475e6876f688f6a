"""The view pointer goal head (research.extension.goal_pointers): it learns a goal that only the
instruction tells, keeps each view in its sector and trains alone on a fixed encoder."""

import math

import pytest
import torch

from difnav_policy.model.goal_head import GoalHead
from research.extension import ResearchConfig
from research.extension.goal_pointers import GoalPointerHead

from research.tests.helpers import tiny_research_policy
from test_goal_head import fit_goal_head, goal_batch


def test_the_view_pointer_learns_a_goal_that_only_the_instruction_tells():
    """Two samples with the same images and different instructions and goals: only the words can
    tell the bearing, and a few steps of the goal loss alone separate them."""
    torch.manual_seed(0)
    policy = tiny_research_policy(goal_auxiliary_weight=1.0, goal_head_kind="view_pointer")
    assert isinstance(policy.goal_head, GoalPointerHead)
    batch = goal_batch(b=2)
    for key in ("pano_rgb", "pano_depth", "history_geometry", "headings"):
        batch[key] = batch[key][:1].expand_as(batch[key]).clone()
    batch["history_mask"] = torch.ones_like(batch["history_mask"])
    batch["goal"] = torch.tensor([[0.5, 0.0, 0.5], [-0.5, 0.0, 0.5]])  # ahead vs behind
    prediction = fit_goal_head(policy, batch)
    err = GoalHead.bearing_error_deg(prediction, batch["goal"])
    assert err.max().item() < 30.0
    assert torch.allclose(prediction[:, 2], batch["goal"][:, 2], atol=0.1)


def test_view_pointer_keeps_each_view_in_its_sector_and_trains_alone_on_a_fixed_encoder():
    from difnav_policy.training.train import warm_start

    source = tiny_research_policy(goal_auxiliary_weight=0.5)
    policy = warm_start(source, {"goal_head_kind": "view_pointer"})
    assert isinstance(policy.goal_head, GoalPointerHead)
    kept = {k: v for k, v in source.state_dict().items() if not k.startswith("goal_head")}
    assert all(torch.equal(v, policy.state_dict()[k]) for k, v in kept.items())  # only the head is new
    batch = goal_batch()
    encoded = policy.state_encoder.encode(batch)
    logits, bearing, distance = policy.goal_head.views(encoded)
    v = batch["headings"].shape[1]
    assert logits.shape == bearing.shape == distance.shape == (3, v)
    # each view's bearing stays within half a view of its heading; distances are fractions of 10 m
    assert ((bearing - encoded.headings).abs() <= math.pi / v + 1e-6).all()
    assert ((distance >= 0) & (distance <= 1)).all()
    for p in policy.state_encoder.parameters():
        p.requires_grad_(False)
    policy.zero_grad()
    policy.compute_loss(batch, generator=torch.Generator().manual_seed(0))["loss"].backward()
    assert policy.goal_head.attend.in_proj_weight.grad.abs().sum() > 0
    # with every view alike, the distance is the views' common one
    with torch.no_grad():
        for p in policy.goal_head.per_view[-1].parameters():
            p.zero_()
        flat = policy.goal_head(encoded)
    assert torch.allclose(flat[:, 2], torch.full((3,), 0.5))  # sigmoid(0)
    with pytest.raises(ValueError, match="goal_head_kind"):
        ResearchConfig(goal_head_kind="pointer")
