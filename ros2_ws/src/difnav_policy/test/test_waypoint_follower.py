"""The waypoint follower's controller (difnav_policy.robot.follower), without ROS: in a kinematic
unicycle loop it reaches goals in front, aside and behind (turning in place first for those
behind), stops within tolerance, never exceeds a velocity or acceleration limit, and commands
zero on a stale goal, stale odometry, a clock going backwards and malformed input."""

import ast
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from difnav_policy.robot.follower import (ALIGNING, CLOCK_RESET, DRIVING, GOAL_TIMEOUT, IDLE,
                                          NO_ODOMETRY, REACHED, ROTATING, STALE_ODOMETRY,
                                          FollowerConfig, Goal, Pose2D, WaypointFollower,
                                          control, ramp, target_velocity, wrap_angle,
                                          yaw_from_quaternion)

DT = 0.05
EPS = 1e-9


def simulate(follower, pose, goal, seconds=30.0, t0=0.0, set_goal=True):
    """Integrates the unicycle under the follower's commands with fresh odometry every step;
    returns the final pose and the (time, pose, command) trace."""
    t = t0
    if set_goal:
        follower.set_goal(goal, t)
    x, y, yaw = pose
    trace = []
    for _ in range(int(round(seconds / DT))):
        follower.set_pose(Pose2D(x, y, yaw), t)
        command = follower.step(t, DT)
        trace.append((t, (x, y, yaw), command))
        x += command.linear * math.cos(yaw) * DT
        y += command.linear * math.sin(yaw) * DT
        yaw = wrap_angle(yaw + command.angular * DT)
        t += DT
        # refreshing the goal as a streaming publisher would keeps it alive past goal_timeout
        follower.set_goal(goal, t)
        if command.mode == REACHED and command.is_zero:
            break
    return (x, y, yaw), trace


def assert_within_limits(config, trace):
    previous = (0.0, 0.0)
    for t, _, command in trace:
        assert 0.0 <= command.linear <= config.max_linear_velocity + EPS, (t, command)
        assert abs(command.angular) <= config.max_angular_velocity + EPS, (t, command)
        if command.mode in (REACHED, DRIVING, ROTATING, ALIGNING):  # not a safety stop
            dv, dw = command.linear - previous[0], command.angular - previous[1]
            assert abs(dv) <= config.max_linear_acceleration * DT + EPS, (t, command)
            assert abs(dw) <= config.max_angular_acceleration * DT + EPS, (t, command)
        previous = (command.linear, command.angular)


@pytest.mark.parametrize("goal", [(3.0, 0.0), (2.0, 2.0), (0.5, -2.0), (-2.0, 0.3), (-1.0, -1.0)],
                         ids=["ahead", "ahead_left", "right", "behind", "behind_right"])
def test_reaches_the_goal_within_tolerance_and_the_limits(goal):
    config = FollowerConfig()
    follower = WaypointFollower(config)
    (x, y, _), trace = simulate(follower, (0.0, 0.0, 0.0), Goal(*goal))
    assert trace[-1][2].mode == REACHED and trace[-1][2].is_zero
    assert math.hypot(goal[0] - x, goal[1] - y) <= config.goal_tolerance
    assert_within_limits(config, trace)


def test_random_goals_and_goal_switches_never_break_a_limit():
    rng = random.Random(4)
    for case in range(40):
        config = FollowerConfig(max_linear_velocity=rng.uniform(0.2, 1.5),
                                max_angular_velocity=rng.uniform(0.5, 3.0),
                                max_linear_acceleration=rng.uniform(0.2, 3.0),
                                max_angular_acceleration=rng.uniform(0.5, 6.0),
                                heading_gain=rng.uniform(0.5, 4.0),
                                linear_gain=rng.uniform(0.3, 3.0),
                                align_heading=rng.random() < 0.5)
        follower = WaypointFollower(config)
        pose = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        first = Goal(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
        second = Goal(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
        # half way to the first goal, the goal changes (the next decision came early)
        pose, trace = simulate(follower, pose, first, seconds=rng.uniform(0.5, 4.0))
        pose, rest = simulate(follower, pose, second, seconds=60.0, t0=trace[-1][0] + DT)
        assert_within_limits(config, trace + rest)
        assert rest[-1][2].mode == REACHED, (case, rest[-1])
        assert math.hypot(second.x - pose[0], second.y - pose[1]) <= config.goal_tolerance
        if config.align_heading:
            assert abs(wrap_angle(second.yaw - pose[2])) <= config.yaw_tolerance + 0.05


def test_a_goal_behind_is_turned_to_in_place_first():
    config = FollowerConfig()
    follower = WaypointFollower(config)
    _, trace = simulate(follower, (0.0, 0.0, 0.0), Goal(-2.0, 0.5))
    assert trace[0][2].mode == ROTATING
    turning = [step for step in trace if step[2].mode == ROTATING]
    assert len(turning) > 10
    assert all(command.linear == 0.0 and command.angular > 0 for _, _, command in turning)
    # no driving while the goal is more than rotate_in_place_angle off the heading
    for _, (x, y, yaw), command in trace:
        bearing = wrap_angle(math.atan2(0.5 - y, -2.0 - x) - yaw)
        if abs(bearing) > config.rotate_in_place_angle and command.mode != REACHED:
            assert command.mode == ROTATING
    x, y, _ = turning[-1][1]
    assert math.hypot(x, y) < 1e-9  # turned on the spot
    assert any(command.mode == DRIVING for _, _, command in trace)


def test_within_tolerance_it_stops_and_stays_stopped():
    config = FollowerConfig(align_heading=False)
    follower = WaypointFollower(config)
    follower.set_goal(Goal(0.2, 0.1), 0.0)
    follower.set_pose(Pose2D(0.0, 0.0, 1.0), 0.0)
    assert follower.step(0.0, DT) == follower.step(DT, DT)
    assert follower.step(2 * DT, DT).mode == REACHED and follower.step(3 * DT, DT).is_zero
    # reached is latched: a drift back out of tolerance does not restart the approach
    follower.set_pose(Pose2D(-0.5, 0.0, 1.0), 4 * DT)
    assert follower.step(4 * DT, DT).mode == REACHED and follower.step(5 * DT, DT).is_zero
    # a new goal does
    follower.set_goal(Goal(2.0, 0.0), 6 * DT)
    assert follower.step(6 * DT, DT).mode in (ROTATING, DRIVING)


def test_reached_ramps_down_within_the_deceleration_limit():
    config = FollowerConfig(align_heading=False)
    follower = WaypointFollower(config)
    (x, y, _), trace = simulate(follower, (0.0, 0.0, 0.0), Goal(1.0, 0.0))
    assert_within_limits(config, trace)
    peak = max(command.linear for _, _, command in trace)
    assert peak > 0.3  # it did speed up
    assert 1.0 - config.goal_tolerance <= x <= 1.0 + config.goal_tolerance  # no large overshoot


def test_a_goal_at_its_own_position_with_a_heading_is_a_turn_in_place():
    config = FollowerConfig()
    follower = WaypointFollower(config)
    (x, y, yaw), trace = simulate(follower, (1.0, 1.0, 0.0), Goal(1.0, 1.0, math.pi / 2))
    assert trace[0][2].mode == ALIGNING
    assert (x, y) == (1.0, 1.0)
    assert abs(wrap_angle(yaw - math.pi / 2)) <= config.yaw_tolerance
    assert trace[-1][2].mode == REACHED
    # without align_heading, or without a heading (the zero quaternion), it is reached at once
    for config, goal in ((FollowerConfig(align_heading=False), Goal(1.0, 1.0, math.pi / 2)),
                         (FollowerConfig(), Goal(1.0, 1.0, None))):
        follower = WaypointFollower(config)
        follower.set_goal(goal, 0.0)
        follower.set_pose(Pose2D(1.0, 1.0, 0.0), 0.0)
        assert follower.step(0.0, DT).mode == REACHED


def test_a_goal_older_than_goal_timeout_is_given_up():
    config = FollowerConfig(goal_timeout=1.0)
    follower = WaypointFollower(config)
    follower.set_goal(Goal(5.0, 0.0), 0.0)
    t = 0.0
    while t < 0.95:
        follower.set_pose(Pose2D(0.0, 0.0, 0.0), t)
        assert follower.step(t, DT).mode == DRIVING
        t += DT
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 1.1)
    command = follower.step(1.1, DT)
    assert command.mode == GOAL_TIMEOUT and command.is_zero
    assert follower.goal is None and follower.step(1.15, DT).mode == IDLE
    # goal_timeout 0 disables it
    follower = WaypointFollower(FollowerConfig(goal_timeout=0.0))
    follower.set_goal(Goal(5.0, 0.0), 0.0)
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 1000.0)
    assert follower.step(1000.0, DT).mode == DRIVING


def test_stale_or_missing_odometry_is_zero_and_the_restart_ramps_from_zero():
    config = FollowerConfig()
    follower = WaypointFollower(config)
    follower.set_goal(Goal(5.0, 0.0), 0.0)
    assert follower.step(0.0, DT).mode == NO_ODOMETRY
    t = 0.0
    for _ in range(20):
        follower.set_pose(Pose2D(0.0, 0.0, 0.0), t)
        moving = follower.step(t, DT)
        t += DT
    assert moving.linear > 0.2
    command = follower.step(t + config.odom_timeout + 0.01, DT)
    assert command.mode == STALE_ODOMETRY and command.is_zero
    t += config.odom_timeout + 0.1
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), t)
    command = follower.step(t, DT)
    assert command.mode == DRIVING
    assert command.linear == pytest.approx(config.max_linear_acceleration * DT)


def test_a_clock_going_backwards_resets_the_controller():
    follower = WaypointFollower()
    follower.set_goal(Goal(5.0, 0.0), 100.0)
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 100.0)
    assert follower.step(100.0, DT).mode == DRIVING
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 3.0)  # e.g. the simulator restarted its /clock
    command = follower.step(3.0, DT)
    assert command.mode == CLOCK_RESET and command.is_zero
    assert follower.goal is None and follower.step(3.05, DT).mode == IDLE
    # the time base is the new one: a goal of the new timeline is followed
    follower.set_goal(Goal(5.0, 0.0), 3.1)
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 3.1)
    assert follower.step(3.1, DT).mode == DRIVING


def test_malformed_input_is_rejected():
    nan, inf = float("nan"), float("inf")
    for bad in ((nan, 0.0, 0.0), (0.0, inf, 0.0), (0.0, 0.0, nan)):
        with pytest.raises(ValueError, match="not finite"):
            Pose2D(*bad)
        with pytest.raises(ValueError, match="not finite"):
            Goal(*bad)
    with pytest.raises(ValueError, match="not finite"):
        yaw_from_quaternion(0.0, 0.0, nan, 1.0)
    assert yaw_from_quaternion(0.0, 0.0, 0.0, 0.0) is None
    assert yaw_from_quaternion(0.0, 0.0, math.sin(0.5), math.cos(0.5)) == pytest.approx(1.0)
    follower = WaypointFollower()
    follower.set_goal(Goal(5.0, 0.0), 0.0)
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 0.0)
    follower.step(0.0, DT)
    follower.clear_pose()  # what the node does with NaN odometry
    assert follower.step(DT, DT) == follower.step(2 * DT, DT)
    assert follower.step(3 * DT, DT).mode == NO_ODOMETRY


@pytest.mark.parametrize("field, value", [("max_linear_velocity", 0.0), ("goal_tolerance", -1.0),
                                          ("odom_timeout", float("nan")), ("goal_timeout", -0.1),
                                          ("rotate_in_place_angle", 4.0), ("heading_gain", True),
                                          ("align_heading", 1)])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        FollowerConfig(**{field: value})


def test_the_pure_law():
    config = FollowerConfig()
    pose = Pose2D(0.0, 0.0, 0.0)
    target = target_velocity(config, pose, Goal(10.0, 0.0))
    assert (target.linear, target.angular) == (config.max_linear_velocity, 0.0)
    assert target.mode == DRIVING
    # near the goal the speed follows linear_gain * distance
    assert target_velocity(config, pose, Goal(0.3, 0.0)).linear == pytest.approx(0.3)
    # one step from rest: the acceleration limit
    step = control(config, pose, Goal(10.0, 0.0), (0.0, 0.0), DT)
    assert step.linear == pytest.approx(config.max_linear_acceleration * DT)
    assert ramp(5.0, 0.0, 1.0, 2.0, 10.0) == 2.0 and ramp(-5.0, 0.0, 1.0, 2.0, 0.5) == -0.5
    assert target_velocity(config, pose, Goal(-3.0, -0.1)).angular == -config.max_angular_velocity


def test_the_follower_and_its_node_import_no_simulator():
    """A robot installs difnav_msgs, difnav_common and difnav_policy only: importing the node must not pull in
    difnav_sim (nor the model: torch), directly or through another difnav_policy module."""
    root = Path(__file__).resolve().parents[1] / "difnav_policy"
    for path in (root / "robot" / "follower.py", root / "nodes" / "waypoint_follower_node.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                assert not name.startswith(("difnav_sim", "torch")), (path.name, name)
                if name.startswith("difnav_policy"):
                    assert name.startswith("difnav_policy.robot"), (path.name, name)
    probe = ("import sys, difnav_policy.nodes.waypoint_follower_node; "
             "print(sorted(m for m in sys.modules if m.split('.')[0] in ('difnav_sim', 'torch')))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


def test_a_reached_goal_does_not_time_out():
    follower = WaypointFollower(FollowerConfig(goal_timeout=1.0))
    follower.set_goal(Goal(0.1, 0.0), 0.0)
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 0.0)
    assert follower.step(0.0, DT).mode == REACHED
    follower.set_pose(Pose2D(0.0, 0.0, 0.0), 5.0)
    command = follower.step(5.0, DT)
    assert command.mode == REACHED and command.is_zero
