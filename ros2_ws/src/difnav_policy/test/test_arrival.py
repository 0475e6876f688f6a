"""The asynchronous decision mode's arrival gate (difnav_policy.robot.arrival)."""

import math

import pytest

from difnav_policy.robot.arrival import NO_PROGRESS, REACHED, TIMEOUT, ArrivalConfig, ArrivalGate


def test_the_first_panorama_of_an_instruction_is_accepted():
    gate = ArrivalGate()
    assert gate.accepts(0.0) and gate.accepts(123.4)
    assert not gate.waiting


def test_closed_while_driving_then_open_for_panoramas_after_the_arrival():
    gate = ArrivalGate(ArrivalConfig(tolerance=0.25))
    gate.goal_sent((1.0, 0.0), 10.0)
    assert gate.waiting and not gate.accepts(10.5)
    assert gate.update((0.5, 0.0), 11.0) is None
    assert not gate.accepts(11.0)
    assert gate.update((0.8, 0.0), 12.0) == REACHED
    assert gate.waited == pytest.approx(2.0)
    # a panorama taken on the way (before the arrival's odometry) is not decided on
    assert not gate.accepts(11.9) and not gate.accepts(12.0)
    assert gate.accepts(12.1)


def test_no_progress_and_timeout_end_the_wait():
    gate = ArrivalGate(ArrivalConfig(no_progress_timeout=5.0, timeout=30.0, min_progress=0.05))
    gate.goal_sent((5.0, 0.0), 0.0)
    assert gate.update((0.0, 0.0), 0.0) is None
    assert gate.update((0.02, 0.0), 4.9) is None  # 2 cm is no progress
    assert gate.update((0.03, 0.0), 5.0) == NO_PROGRESS

    gate.goal_sent((100.0, 0.0), 0.0)
    for t in range(1, 30):
        assert gate.update((float(t), 0.0), float(t)) is None  # progressing steadily
    assert gate.update((30.0, 0.0), 30.0) == TIMEOUT


def test_bad_input_is_ignored_or_refused():
    gate = ArrivalGate()
    gate.goal_sent((1.0, 1.0), 0.0)
    assert gate.update((math.nan, 0.0), 1.0) is None and gate.waiting
    with pytest.raises(ValueError, match="not finite"):
        gate.goal_sent((math.inf, 0.0), 0.0)
    with pytest.raises(ValueError, match="tolerance"):
        ArrivalConfig(tolerance=-1.0)
    # a clock that jumps back (a restarted bag) restarts the wait from there, no early timeout
    gate = ArrivalGate(ArrivalConfig(timeout=10.0))
    gate.goal_sent((5.0, 0.0), 100.0)
    assert gate.update((0.0, 0.0), 1.0) is None
    assert gate.update((1.0, 0.0), 9.0) is None
    gate.reset()
    assert not gate.waiting and gate.accepts(0.0)


def test_after_an_instruction_only_a_later_panorama_is_decided_on():
    gate = ArrivalGate()
    gate.reset(50.0)
    assert not gate.accepts(49.9) and not gate.accepts(50.0) and gate.accepts(50.1)
