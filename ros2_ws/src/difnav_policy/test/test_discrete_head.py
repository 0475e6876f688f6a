"""The CMA-style discrete baseline: labels from expert waypoints, motion of each action, the
policy's loss and acting, and the agent's goal heading (a turn in place keeps the position)."""

import math

import numpy as np
import pytest
import torch

from difnav_policy.agent import NavigatorAgent, goal_heading
from difnav_policy.model import DifNavConfig, DifNavPolicy
from difnav_policy.model.discrete_head import (FORWARD, STOP, TURN_LEFT, TURN_RIGHT, action_motion,
                                               discrete_labels)
from test_model import TINY, feature_batch

torch.set_num_threads(1)
TURN = math.radians(15.0)


def test_labels_follow_the_expert_waypoint_bearing():
    bearings = [0.0, math.radians(7.0), math.radians(8.0), math.radians(-8.0), math.radians(170.0), 0.0]
    action = torch.tensor([[[0.5 * math.cos(b), 0.5 * math.sin(b)]] for b in bearings])
    stop = torch.tensor([False, False, False, False, False, True])
    assert discrete_labels(action, stop, TURN).tolist() == [FORWARD, FORWARD, TURN_LEFT, TURN_RIGHT,
                                                           TURN_LEFT, STOP]
    with pytest.raises(ValueError, match="horizon, 2"):
        discrete_labels(torch.zeros(3, 2), torch.zeros(3, dtype=torch.bool), TURN)


def test_action_motion():
    offset, turn = action_motion(torch.tensor([STOP, FORWARD, TURN_LEFT, TURN_RIGHT]), 0.25, TURN)
    np.testing.assert_allclose(offset.numpy(), [[0, 0], [0.25, 0], [0, 0], [0, 0]])
    np.testing.assert_allclose(turn.numpy(), [0, 0, TURN, -TURN])


def test_config_rejects_bad_discrete_settings():
    with pytest.raises(ValueError, match="horizon must be 1"):
        DifNavConfig(action_head="discrete", horizon=2)
    with pytest.raises(ValueError, match="turn_angle_deg"):
        DifNavConfig(turn_angle_deg=0.0)
    with pytest.raises(ValueError, match="forward_step_m"):
        DifNavConfig(forward_step_m=-0.25)


def test_discrete_policy_learns_its_labels_and_acts_on_them():
    torch.manual_seed(0)
    policy = DifNavPolicy(DifNavConfig(**TINY, action_head="discrete"))
    batch = feature_batch(b=4)
    # One sample per action: stop, straight ahead, 60 degrees left, 60 degrees right.
    batch["action"] = torch.tensor([[[0.5, 0.0]], [[0.5, 0.0]], [[0.25, 0.43]], [[0.25, -0.43]]])
    batch["stop"] = torch.tensor([True, False, False, False])
    opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=3e-3)
    losses = []
    for _ in range(40):
        out = policy.compute_loss(batch)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(float(out["diffusion"]))
    assert losses[-1] < 0.2 * losses[0]
    act = policy.act(batch, num_samples=3)
    assert act.stop.tolist() == [True, False, False, False]
    assert torch.equal(act.stop, act.stop_score < act.threshold)
    np.testing.assert_allclose(act.turn.numpy(), [0.0, 0.0, TURN, -TURN], atol=1e-6)
    np.testing.assert_allclose(act.chosen[:, 0].numpy(), [[0, 0], [0.25, 0], [0, 0], [0, 0]], atol=1e-6)
    assert act.samples.shape == (4, 3, 1, 2)


def test_goal_heading():
    pose = (1.0, 2.0, 0.0, math.pi - 0.1)
    assert goal_heading(np.zeros(2), pose, turn=0.2) == pytest.approx(-math.pi + 0.1)
    assert goal_heading(np.zeros(2), pose) == pytest.approx(pose[3])
    assert goal_heading(np.array([0.0, 0.5]), (0, 0, 0, 0.0)) == pytest.approx(math.pi / 2)


def test_agent_turns_in_place_with_a_discrete_checkpoint():
    torch.manual_seed(0)
    config = DifNavConfig(num_views=4, rgb_hw=(32, 32), depth_hw=(32, 32), rgb_input_size=32,
                          **{**TINY, "depth_input_size": 16}, action_head="discrete")
    agent = NavigatorAgent(DifNavPolicy(config), num_samples=2, seed=0, optimize=False)
    agent.reset("turn left and go to the kitchen")
    rng = np.random.default_rng(0)
    pose = np.array([1.0, 2.0, 0.0, 0.3])
    decision = agent.decide(rng.integers(0, 256, (4, 32, 32, 3), dtype=np.uint8),
                            rng.uniform(0.5, 5.0, (4, 32, 32)).astype(np.float32),
                            np.arange(4) * math.pi / 2, pose)
    step = np.linalg.norm(decision.waypoint_world[:2] - pose[:2])
    turn = math.remainder(decision.heading_world - pose[3], 2 * math.pi)
    # Exactly one of: stop, a 0.25 m step straight ahead, a 15 degree turn in place.
    if decision.stop:
        assert step < 1e-9
    elif step > 1e-9:
        assert step == pytest.approx(0.25) and turn == pytest.approx(0.0, abs=1e-9)
    else:
        assert abs(turn) == pytest.approx(TURN)
