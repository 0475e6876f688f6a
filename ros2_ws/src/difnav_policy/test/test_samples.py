"""Training samples: agent-frame targets, skipped labels, history selection."""

import math

import numpy as np
import pytest

from difnav_policy.data.records import DecisionRecord, EpisodeRecord
from difnav_policy.data.samples import build_samples, samples_from_record, world_to_agent
from difnav_policy.history import HistoryBuffer


def decision(step, pose, waypoint, label_valid=True, stop=False, distance=5.0):
    return DecisionRecord(
        step=step, rgb=np.zeros((12, 2, 2, 3), np.uint8), depth=np.zeros((12, 2, 2), np.float32),
        headings=np.zeros(12, np.float32), pose=pose, label_valid=label_valid,
        expert_waypoint=np.asarray(waypoint, float), expert_stop=stop,
        expert_geodesic_distance=distance, expert_executed=True,
        executed_waypoint=np.asarray(waypoint, float), executed_stop=False,
        policy_waypoint=np.zeros(3), policy_stop=False, policy_predicted_distance=0.0,
    )


def test_target_of_agent_facing_north_is_straight_ahead():
    # Yaw 90 deg faces world +y (north); an expert waypoint 0.5 m north is 0.5 m forward.
    record = EpisodeRecord(episode_id="n", decisions=[
        decision(0, (2.0, 3.0, 0.0, math.pi / 2), (2.0, 3.5, 0.0), distance=4.2, stop=False),
    ])
    (s,) = samples_from_record(record, 0)
    assert s.action.shape == (1, 2)
    np.testing.assert_allclose(s.action[0], (0.5, 0.0), atol=1e-6)
    assert s.distance == pytest.approx(4.2) and s.stop is False and s.history == ()


def test_agent_frame_left_is_positive_y():
    np.testing.assert_allclose(world_to_agent((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, math.pi / 2)),
                               (0.0, 1.0), atol=1e-12)  # west of an agent facing north: left
    np.testing.assert_allclose(world_to_agent((1.0, 1.0, 0.0), (0.0, 0.0, 0.0, math.pi)),
                               (-1.0, -1.0), atol=1e-12)


def test_missing_labels_are_skipped_but_stay_in_history():
    poses = [(0.5 * i, 0.0, 0.0, 0.0) for i in range(5)]
    record = EpisodeRecord(episode_id="m", decisions=[
        decision(i, p, (p[0] + 0.5, 0.0, 0.0), label_valid=i not in (1, 3), stop=i == 4)
        for i, p in enumerate(poses)
    ])
    samples = samples_from_record(record, 7, history_len=3)
    assert [s.decision for s in samples] == [0, 2, 4]
    assert all(s.episode == 7 for s in samples)
    assert samples[1].history == (1, 0)  # unlabelled decision 1 was still seen
    assert samples[2].history == (3, 2, 1)
    assert samples[2].path_distance == pytest.approx(2.0) and samples[2].stop is True
    for s in samples:
        np.testing.assert_allclose(s.action[0], (0.5, 0.0), atol=1e-9)


def test_history_follows_history_buffer_forms():
    poses = [(0.5 * i, 0.0, 0.0, 0.0) for i in range(10)]
    record = EpisodeRecord(episode_id="h", decisions=[
        decision(i, p, (p[0] + 0.5, 0.0, 0.0)) for i, p in enumerate(poses)])
    sparse = samples_from_record(record, 0, history_len=3, history_form="sparse", sparse_stride=4)
    buffer = HistoryBuffer(3, "sparse", 4)
    for i in range(9):
        buffer.push({}, poses[i], 0.5 * i, i)
    assert sparse[9].history == tuple(e.step for e in buffer.select()) == (8, 4, 0)
    assert all(s.history == () for s in samples_from_record(record, 0, history_len=3,
                                                            history_form="current_only"))


def test_spacing_rescales_direction_only():
    record = EpisodeRecord(episode_id="s", decisions=[
        decision(0, (0.0, 0.0, 0.0, 0.0), (0.3, 0.4, 0.0)),
        decision(1, (0.0, 0.0, 0.0, 0.0), (0.001, 0.0, 0.0), stop=True)])
    a, b = build_samples([record], spacing=0.25)
    np.testing.assert_allclose(a.action[0], (0.15, 0.2), atol=1e-6)
    np.testing.assert_allclose(b.action[0], (0.001, 0.0), atol=1e-7)  # a stop's tiny offset stays


def test_wrong_input_raises():
    record = EpisodeRecord(episode_id="w", decisions=[
        decision(0, (0.0, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0))])
    with pytest.raises(ValueError, match="not finite"):
        samples_from_record(record, 0)
    with pytest.raises(ValueError, match="horizon must be 1"):
        samples_from_record(record, 0, horizon=8)
    dup = EpisodeRecord(episode_id="d", decisions=[
        decision(0, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        decision(0, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0))])
    with pytest.raises(ValueError, match="appears twice"):
        samples_from_record(dup, 0)
