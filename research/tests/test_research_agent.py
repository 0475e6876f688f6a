"""The research agent: the stop over decisions (stop_signal "goal_head", stop_consecutive,
goal_stop_fallback) and the diagnosis controls' inputs."""

import dataclasses

import pytest
import torch

from difnav_policy.agent import NavigatorAgent
from research.extension import ResearchAgent, ResearchConfig, ResearchPolicy

from test_agent import HW, V, observation

torch.set_num_threads(1)


def goal_head_config(**fields):
    """A small agent's config with a goal head and these fields."""
    return ResearchConfig(num_views=V, rgb_hw=HW, depth_hw=HW, rgb_input_size=64, hidden_size=64, num_heads=4,
                          panorama_layers=1, cross_modal_layers=1, instruction_layers=1, down_dims=(32, 64),
                          diffusion_step_embed_dim=32, depth_input_size=16, depth_cnn_channels=(8, 16),
                          goal_auxiliary_weight=0.5, **fields)


def test_a_goal_head_stop_fires_on_the_goal_distance_after_its_run_of_decisions():
    torch.manual_seed(0)
    config = goal_head_config(goal_head_kind="view_pointer", stop_signal="goal_head", goal_stop_m=50.0,
                              stop_consecutive=3)
    agent = ResearchAgent(ResearchPolicy(config), num_samples=2, seed=1, optimize=False)
    for _ in range(2):  # a new episode restarts the run
        agent.reset("Go through the doorway and stop next to the plant.")
        stops = []
        for step in range(4):
            rgb, depth, headings = observation(step)
            d = agent.decide(rgb, depth, headings, (1.0, 2.0, 0.0, 0.3))
            # the goal head's distance (at most 10 m) is always below 50 m: the signal fires every time
            assert d.predicted_distance == pytest.approx(d.goal_distance_m) and d.threshold == 50.0
            stops.append(d.stop)
        assert stops == [False, False, True, True]
    with pytest.raises(ValueError, match="needs a goal head"):
        ResearchConfig(stop_signal="goal_head")
    with pytest.raises(ValueError, match="stop_consecutive"):
        ResearchConfig(stop_consecutive=0)


def test_a_landmark_stop_falls_back_to_the_distance_head_until_the_landmark_is_found():
    torch.manual_seed(0)
    config = goal_head_config(goal_head_kind="landmark_pointer", stop_signal="goal_head", goal_stop_m=0.01,
                              goal_stop_fallback=True, goal_seen_m=0.01,
                              stop_threshold=10.0)  # the distance head's stop fires at every decision
    policy = ResearchPolicy(config)
    agent = ResearchAgent(policy, num_samples=2, seed=1, optimize=False)
    agent.reset("Stop in the kitchen.")
    rgb, depth, headings = observation(0)
    # the landmark is never within 1 cm: the distance head's stop decides
    assert agent.decide(rgb, depth, headings, (1.0, 2.0, 0.0, 0.3)).stop
    found = ResearchPolicy(dataclasses.replace(config, goal_seen_m=50.0))
    found.load_state_dict(policy.state_dict())
    agent = ResearchAgent(found, num_samples=2, seed=1, optimize=False)
    agent.reset("Stop next to the plant.")
    # the landmark counts as found at once (within 50 m) and is never within 1 cm: no stop
    assert not any(agent.decide(*observation(step), (1.0, 2.0, 0.0, 0.3)).stop for step in range(3))
    with pytest.raises(ValueError, match="needs stop_signal 'goal_head'"):
        ResearchConfig(goal_stop_fallback=True)
    with pytest.raises(ValueError, match="goal_seen_m"):
        ResearchConfig(goal_seen_m=0.0)


def test_the_research_agent_takes_the_controls_inputs_that_the_products_never_does():
    import inspect

    from difnav_policy.model import DifNavConfig, DifNavPolicy

    plain = goal_head_config()
    with pytest.raises(TypeError, match="ResearchPolicy"):
        ResearchAgent(DifNavPolicy(DifNavConfig.from_dict({k: v for k, v in plain.to_dict().items()
                                                           if k in DifNavConfig.field_names()})))
    with pytest.raises(TypeError, match="needs a DifNavConfig"):
        DifNavPolicy(plain)  # a research config's levers would be ignored
    assert "goal" not in inspect.signature(NavigatorAgent.reset).parameters
    assert "landmark" not in inspect.signature(NavigatorAgent.decide).parameters
    torch.manual_seed(0)
    agent = ResearchAgent(ResearchPolicy(goal_head_config(privileged_goal=True)), num_samples=2, seed=1,
                          optimize=False)
    with pytest.raises(ValueError, match="privileged_goal"):
        agent.reset("Stop next to the plant.")
    agent.reset("Stop next to the plant.", goal=[3.0, 2.0, 0.0])
    d = agent.decide(*observation(0), (1.0, 2.0, 0.0, 0.3))
    assert d.waypoint_world.shape == (3,)
