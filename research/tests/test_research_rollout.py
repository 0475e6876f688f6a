"""In-process episodes of research checkpoints: the diagnosis controls get their inputs
(ResearchRollout), and the stop-rule replay's premise (a never-stop trace replays a normal run)."""

import math

import pytest
import torch

from difnav_policy.agent import NavigatorAgent
from difnav_policy.evaluation.in_process import InProcessRollout, RolloutOptions
from difnav_policy.model.config import DifNavConfig
from difnav_policy.model.policy import DifNavPolicy
from research.extension import ResearchAgent, ResearchConfig, ResearchPolicy, ResearchRollout

from test_in_process import env  # noqa: F401 (fixture)


def privileged_agent(point: str) -> ResearchAgent:
    """A tiny untrained privileged_goal agent with the given privileged_goal_point."""
    config = ResearchConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                            hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                            distance_mlp=(16,), privileged_goal=True, privileged_goal_point=point)
    torch.manual_seed(0)
    return ResearchAgent(ResearchPolicy(config), num_samples=2, seed=0, optimize=False)


def test_a_point_goal_policy_runs_in_process_and_needs_its_goal(env):
    agent = privileged_agent("goal")
    with pytest.raises(ValueError, match="privileged_goal"):
        agent.reset("walk to the sofa")
    rollout = ResearchRollout(env, agent, RolloutOptions(alpha=0.0, never_stop=True))
    outcome = rollout.run(env.episode_ids[0])
    assert outcome.decisions == 40 and outcome.result["end_reason"] == "max_steps"
    assert len(outcome.samples) == 40


def test_a_stated_goal_policy_gets_the_point_its_instruction_names(env):
    agent = privileged_agent("stated")
    with pytest.raises(ValueError, match="the point its instruction names"):
        agent.reset("walk to the sofa", goal=[1.0, 2.0, 0.0])
    outcome = ResearchRollout(env, agent, RolloutOptions(alpha=0.0, never_stop=True)).run(env.episode_ids[0])
    assert outcome.decisions == 40
    from research.landmarks.scenes import stated_goal

    assert agent.stated_goal.tolist() == stated_goal(env.scene.annotations, env.episode.goal_position).tolist()


def test_a_perfect_detector_policy_gets_the_landmarks_row_at_every_decision(env):
    agent = privileged_agent("landmark_in_sight")
    agent.reset("walk to the sofa")
    observation = env.reset(env.episode_ids[0])
    with pytest.raises(ValueError, match="perfect-landmark-detector"):
        agent.decide(observation.frame.rgb, observation.frame.depth, observation.frame.headings, observation.pose)
    outcome = ResearchRollout(env, agent, RolloutOptions(alpha=0.0, never_stop=True)).run(env.episode_ids[0])
    assert outcome.decisions == 40


def test_a_traced_never_stop_run_replays_the_checkpoints_own_stop_rule(env):
    """The stop-rule replay's premise: stopping changes nothing before the stop, so a rule
    replayed on a never-stop trace ends the episode where a normal run with that rule stops."""
    from research.stops.stop_rules import StopRule, replay

    config = DifNavConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                          hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                          distance_mlp=(16,), goal_auxiliary_weight=0.5)
    torch.manual_seed(1)
    policy = DifNavPolicy(config)
    policy.fit_action_stats(torch.tensor([[[0.5, 0.3]], [[-0.2, -0.4]]]))
    episode_id = env.episode_ids[1]
    tracer = InProcessRollout(env, NavigatorAgent(policy, num_samples=2, seed=0, optimize=False),
                              RolloutOptions(alpha=0.0, never_stop=True, trace=True))
    tracer.run(env.episode_ids[0])  # an earlier episode of another length must not matter
    traced = tracer.run(episode_id)
    assert len(traced.trace) == traced.decisions == 40
    assert all(math.isfinite(d["goal_distance_m"]) and d["distance_to_goal_m"] >= 0 for d in traced.trace)
    scores = sorted(d["stop_score"] for d in traced.trace)
    threshold = 0.5 * (scores[len(scores) // 2] + scores[len(scores) // 2 + 1])
    episode = {"episode_id": episode_id, "trajectory_id": "t", "scene_category": "open_area",
               "success_radius_m": 3.0, "final_distance_m": traced.result["navigation_error"],
               "decisions": traced.trace}
    replayed = replay(episode, StopRule("score", threshold))
    policy.distance_head.threshold = threshold
    normal = InProcessRollout(env, NavigatorAgent(policy, num_samples=2, seed=0, optimize=False),
                              RolloutOptions(alpha=0.0)).run(episode_id)
    assert normal.result["end_reason"] == "stop" and replayed["stopped"]
    assert normal.decisions - 1 == replayed["steps"]
    assert normal.result["navigation_error"] == pytest.approx(replayed["final_distance_m"], abs=1e-6)
