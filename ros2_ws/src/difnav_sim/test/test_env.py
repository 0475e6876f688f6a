import math

import numpy as np
import pytest

from difnav_sim.tasks.dataset import make_dataset
from difnav_sim.tasks.env import (EpisodeNotFoundError, EpisodeNotRunningError, InvalidGoalError,
                                  VLNCEEnv)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("envdata")
    make_dataset(out, categories=["open_area"], scenes_per_category=1, episodes_per_scene=2, seed=2,
                 min_distance=4.0, max_distance=12.0, progress=False)
    return out


@pytest.fixture()
def env(dataset_dir):
    return VLNCEEnv(dataset_dir, split="train", width=16, height=16, num_views=4)


def test_follow_reference_path_and_stop(env):
    observation = env.reset()
    episode = env.episode
    assert observation.frame.rgb.shape == (4, 16, 16, 3) and observation.frame.depth.shape == (4, 16, 16)
    assert np.allclose(observation.pose[:2], episode.start_position[:2], atol=0.05)
    assert observation.pose[3] == pytest.approx(episode.start_yaw)
    # 0.5 m waypoints along the expert path
    for waypoint in episode.reference_path[2::2]:
        outcome = env.step(waypoint)
        assert not outcome.done
    env.step(episode.reference_path[-1])
    metrics = env.stop()
    assert env.done and metrics.end_reason == "stop"
    assert metrics.success and metrics.oracle_success
    assert metrics.navigation_error < 0.5
    assert metrics.spl > 0.9 and metrics.ndtw > 0.8
    assert metrics.steps == len(episode.reference_path[2::2]) + 1 == len(env.trajectory) - 1
    assert env.result("stop") is metrics
    with pytest.raises(EpisodeNotRunningError):
        env.step(episode.reference_path[-1])


def test_nan_goal_rejected_and_counted(env):
    env.reset()
    before = env.pose
    for bad in ([math.nan, 0.0, 0.0], [0.0, math.inf, 0.0], [1.0, 2.0]):
        with pytest.raises(InvalidGoalError):
            env.step(bad)
    assert env.pose == before and env.steps == 0
    env.reject_goal("unknown frame 'map'")
    assert env.stop().rejected_goals == 4


def test_goal_at_the_agent_with_a_yaw_turns_in_place(env):
    env.reset()
    x, y, z, yaw = env.pose
    outcome = env.step([x, y, z], yaw=yaw + 3 * math.pi / 2)
    assert outcome.observation.pose[:3] == (x, y, z) and not outcome.collided
    assert outcome.observation.pose[3] == pytest.approx(math.remainder(yaw - math.pi / 2, 2 * math.pi))
    assert env.steps == 1 and len(env.trajectory) == 2
    # A yaw of a goal that moves the agent is ignored: it faces the way it walked.
    ahead = [x + 0.3 * math.cos(yaw), y + 0.3 * math.sin(yaw), z]
    moved = env.step(ahead, yaw=yaw).observation.pose
    assert moved[3] == pytest.approx(math.atan2(ahead[1] - y, ahead[0] - x), abs=1e-6)
    with pytest.raises(InvalidGoalError, match="yaw"):
        env.step([x, y, z], yaw=math.nan)
    assert env.stop().rejected_goals == 1


def test_long_goal_clipped(env):
    env.reset()
    x, y, z, yaw = env.pose
    target = env.episode.goal_position
    outcome = env.step(target)
    moved = np.linalg.norm(np.array(outcome.observation.pose[:2]) - [x, y])
    assert outcome.clipped and env.clipped_goals == 1
    assert moved <= 0.75 + 1e-6


def test_unknown_episode_and_order(env, dataset_dir):
    with pytest.raises(EpisodeNotFoundError, match="'no-such-id'"):
        env.reset("no-such-id")
    ids = env.episode_ids
    env.reset()
    assert env.episode.episode_id == ids[0]
    env.reset()
    assert env.episode.episode_id == ids[1]
    env.reset(ids[4])
    assert env.episode.episode_id == ids[4]
    env.reset()
    assert env.episode.episode_id == ids[5]
    env.reset(split="val_unseen")
    assert env.split == "val_unseen" and env.episode.episode_id == env.episode_ids[0]


def test_max_steps_ends_episode(dataset_dir):
    env = VLNCEEnv(dataset_dir, split="val_seen", width=8, height=8, num_views=2, max_steps=3)
    env.reset()
    x, y, z, _ = env.pose
    outcomes = [env.step([x, y, z]) for _ in range(3)]
    assert [o.done for o in outcomes] == [False, False, True]
    assert env.done and env.last_result.end_reason == "max_steps" and env.last_result.steps == 3


def test_oracle_leads_to_the_goal(env):
    env.reset()
    for _ in range(60):
        answer = env.oracle(radius=0.5)
        if answer.stop and answer.geodesic_distance < 1.0:
            break
        env.step(answer.waypoint)
    metrics = env.stop()
    assert metrics.success and metrics.spl > 0.8
