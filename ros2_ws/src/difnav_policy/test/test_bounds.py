"""The bounds' decision rules: forward, random and oracle."""

import math

import numpy as np
import pytest

from difnav_policy.baselines.bounds import (ForwardRule, OracleAnswer, OracleFailedError,
                                            OracleRule, RandomRule, make_rule, waypoint_at_heading)


def test_waypoint_at_heading_is_in_the_agent_frame():
    pose = (1.0, 2.0, 0.3, math.pi / 2)  # facing +y
    np.testing.assert_allclose(waypoint_at_heading(pose, 0.0, 0.5), [1.0, 2.5, 0.3], atol=1e-12)
    np.testing.assert_allclose(waypoint_at_heading(pose, math.pi / 2, 0.5), [0.5, 2.0, 0.3],
                               atol=1e-12)  # left of +y is -x


def test_forward_goes_straight_then_stops_after_its_moves():
    rule = ForwardRule(spacing=0.5, stop_after=3)
    rule.reset("go")
    pose = (0.0, 0.0, 1.2, math.radians(30))
    path = []
    for _ in range(3):
        decision = rule.decide(pose)
        assert not decision.stop
        step = decision.waypoint_world - np.array(pose[:3])
        assert np.linalg.norm(step) == pytest.approx(0.5)
        assert math.atan2(step[1], step[0]) == pytest.approx(pose[3])
        assert step[2] == 0.0
        np.testing.assert_array_equal(decision.samples_world, decision.waypoint_world[None])
        path.append(decision.waypoint_world)
        pose = (*decision.waypoint_world, pose[3])
    np.testing.assert_allclose(path[-1], [1.5 * math.cos(pose[3]), 1.5 * math.sin(pose[3]), 1.2])
    stop = rule.decide(pose)
    assert stop.stop and stop.samples_world.shape == (0, 3)
    np.testing.assert_allclose(stop.waypoint_world, pose[:3])
    rule.reset("again")
    assert not rule.decide(pose).stop


def test_forward_with_zero_moves_stops_at_once():
    assert ForwardRule(stop_after=0).decide((0, 0, 0, 0)).stop


def test_random_is_within_the_spacing_uniform_and_seeded():
    pose = (3.0, -1.0, 0.0, 0.7)
    rule = RandomRule(spacing=0.5, stop_probability=0.0, seed=4)
    rule.reset("walk to the kitchen")
    headings = []
    for _ in range(2000):
        decision = rule.decide(pose)
        step = decision.waypoint_world - np.array(pose[:3])
        assert not decision.stop
        assert np.linalg.norm(step) == pytest.approx(0.5) and step[2] == 0.0
        headings.append(math.atan2(step[1], step[0]))
    counts, _ = np.histogram(headings, bins=8, range=(-math.pi, math.pi))
    assert counts.min() > 180 and counts.max() < 320  # 250 expected per bin

    def walk(seed, instruction, steps=20):
        rule = RandomRule(seed=seed, stop_probability=0.2)
        rule.reset(instruction)
        return [(d.stop, tuple(d.waypoint_world)) for d in (rule.decide(pose) for _ in range(steps))]

    assert walk(1, "a") == walk(1, "a")
    assert walk(1, "a") != walk(2, "a")
    assert walk(1, "a") != walk(1, "b")


def test_random_stops_at_its_probability():
    rule = RandomRule(stop_probability=1 / 30, seed=0)
    rule.reset("x")
    stops = sum(rule.decide((0, 0, 0, 0)).stop for _ in range(6000))
    assert 150 < stops < 250  # 200 expected
    always = RandomRule(stop_probability=1.0)
    always.reset("x")
    assert always.decide((0, 0, 0, 0)).stop


def test_oracle_rule_executes_the_oracle_answer():
    rule = OracleRule(spacing=0.5)
    pose = (0.0, 0.0, 0.0, 0.0)
    move = rule.decide(pose, OracleAnswer(True, (0.3, 0.4, 0.1), 4.2, False))
    assert not move.stop and move.predicted_distance == 4.2
    np.testing.assert_allclose(move.waypoint_world, [0.3, 0.4, 0.1])
    np.testing.assert_allclose(move.samples_world, [[0.3, 0.4, 0.1]])
    stop = rule.decide(pose, OracleAnswer(True, (0.0, 0.0, 0.0), 0.2, True))
    assert stop.stop and stop.predicted_distance == 0.2
    with pytest.raises(OracleFailedError, match="no episode is running"):
        rule.decide(pose, OracleAnswer(False, (0, 0, 0), math.nan, False, "no episode is running"))
    with pytest.raises(OracleFailedError, match="not a finite"):
        rule.decide(pose, OracleAnswer(True, (math.nan, 0, 0), 1.0, False))


def test_wrong_parameters_and_poses_are_named():
    with pytest.raises(ValueError, match="unknown baseline kind 'greedy'"):
        make_rule("greedy")
    with pytest.raises(ValueError, match="spacing"):
        make_rule("forward", spacing=0.0)
    with pytest.raises(ValueError, match="stop_probability"):
        make_rule("random", stop_probability=1.5)
    with pytest.raises(ValueError, match="stop_after"):
        make_rule("forward", stop_after=-1)
    with pytest.raises(ValueError, match="seed"):
        make_rule("random", seed=-3)
    with pytest.raises(ValueError, match="pose must be a finite"):
        ForwardRule().decide((0.0, math.inf, 0.0, 0.0))
    assert isinstance(make_rule("oracle", spacing=0.25), OracleRule)
