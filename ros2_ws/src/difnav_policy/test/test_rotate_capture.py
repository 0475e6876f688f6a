"""Rotate-in-place capture (difnav_policy.robot.rotate): when the robot turns, for how long, and
which frame each view comes from."""

import math

import pytest

from difnav_policy.robot.rotate import IDLE, TURNING, WAITING, RotateCapture, RotateConfig, wrap

DT = 0.02


def drive(capture, x, y, yaw, t, seconds, spin=None):
    """Feed odometry at 50 Hz; a commanded angular velocity turns the robot. Returns the commands."""
    commands = []
    for _ in range(round(seconds / DT)):
        command = capture.odometry(x, y, yaw, t)
        if command is not None:
            commands.append(command)
            spin = command
        yaw = wrap(yaw + (spin or 0.0) * DT)
        t += DT
    return commands, yaw, t


def test_an_instruction_starts_a_turn_once_the_robot_is_still_and_the_turn_is_complete():
    config = RotateConfig(angular_velocity=1.0, settle_time=0.5)
    capture = RotateCapture(config)
    assert capture.odometry(0.0, 0.0, 0.0, 0.0) is None and capture.state == IDLE
    capture.instruction(0.0)
    commands, yaw, t = drive(capture, 0.0, 0.0, 0.3, 0.0, 0.4)
    assert commands == [] and capture.state == WAITING  # not still for settle_time yet
    commands, yaw, t = drive(capture, 0.0, 0.0, yaw, t, 0.2)
    assert capture.state == TURNING and commands and commands[0] == 1.0
    # frames while turning, each with its yaw
    while capture.state == TURNING:
        capture.frame(("frame", yaw), yaw)
        commands, yaw, t = drive(capture, 0.0, 0.0, yaw, t, 0.1, spin=1.0)
    assert commands[-1] == 0.0
    assert config.turn <= capture.turn_time * 1.0 + 0.05 and capture.turn_time < config.turn + 0.2
    chosen = capture.take()
    assert len(chosen) == 12 and capture.take() is None
    for i, ((_, frame_yaw), relative) in enumerate(chosen):
        # each view from a frame within one frame step (0.1 rad) of its heading
        assert abs(wrap(relative - 2 * math.pi * i / 12)) <= 0.06
        assert relative == pytest.approx(wrap(frame_yaw - yaw), abs=1e-9)


def test_after_a_waypoint_it_waits_for_arrival_and_nothing_after_a_stop():
    capture = RotateCapture(RotateConfig(stall_time=3.0, settle_time=0.5, tolerance=0.25))
    capture.waypoint((2.0, 0.0), 0.0)
    commands, _, t = drive(capture, 0.0, 0.0, 0.0, 0.0, 2.0)
    assert commands == []  # still, but 2 m from the waypoint and before stall_time
    commands, _, t = drive(capture, 0.0, 0.0, 0.0, t, 1.5)
    assert commands and capture.state == TURNING  # stalled: counts as arrived
    capture.waypoint((0.1, 0.0), t)
    commands, _, t = drive(capture, 0.0, 0.0, 0.0, t, 0.6)
    assert commands and capture.state == TURNING  # reached and still
    capture.stopped()
    commands, _, t = drive(capture, 0.0, 0.0, 0.0, t, 5.0)
    assert commands == [] and capture.state == IDLE and capture.take() is None


def test_bad_input_is_ignored_or_refused():
    capture = RotateCapture()
    capture.instruction(0.0)
    assert capture.odometry(math.nan, 0.0, 0.0, 0.1) is None
    capture.frame("frame", math.nan)
    assert capture.frames == []
    with pytest.raises(ValueError, match="angular_velocity"):
        RotateConfig(angular_velocity=0.0)
    with pytest.raises(ValueError, match="num_views"):
        RotateConfig(num_views=0)
