"""The episode's stop over decisions: runs in a row, and the fallback to the distance head until
the landmark is found."""

import math

import pytest

from research.extension.episode_stop import EpisodeStop


def test_the_stop_needs_its_run_of_decisions_and_a_new_episode_restarts_it():
    stop = EpisodeStop(consecutive=2)
    assert [stop.update(f) for f in (True, False, True, True, True)] == [False, False, False, True, True]
    stop.reset()
    assert not stop.update(True)
    # without the fallback the distance head's own stop is not read
    assert not EpisodeStop().update(False, head_fires=True, goal_distance_m=10.0)


def test_the_fallback_holds_until_the_landmark_is_first_within_seen_m():
    stop = EpisodeStop(fallback=True, seen_m=9.0)
    assert stop.update(False, head_fires=True, goal_distance_m=10.0)  # nothing found: the head's stop
    stop.reset()
    assert not stop.update(False, head_fires=False, goal_distance_m=10.0)
    assert not stop.update(False, head_fires=True, goal_distance_m=4.0)  # found at this very decision
    assert not stop.update(False, head_fires=True, goal_distance_m=10.0)  # found once is found
    assert stop.update(True, head_fires=False, goal_distance_m=1.0)
    stop.reset()
    assert stop.update(False, head_fires=True, goal_distance_m=math.nan)  # no goal head: never found
    with pytest.raises(ValueError, match="consecutive"):
        EpisodeStop(consecutive=0)
    with pytest.raises(ValueError, match="seen_m"):
        EpisodeStop(seen_m=math.inf)
