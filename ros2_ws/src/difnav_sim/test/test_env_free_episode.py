"""Free episodes (VLNCEEnv.start_free): a user's own instruction where the agent stands, with
no goal; the path is counted, nothing is scored."""

import math

import numpy as np
import pytest

from difnav_sim.tasks.dataset import make_dataset
from difnav_sim.tasks.env import NoGoalError, VLNCEEnv


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("freedata")
    make_dataset(out, categories=["open_area"], scenes_per_category=1, episodes_per_scene=2, seed=2,
                 min_distance=4.0, max_distance=12.0, progress=False)
    return out


@pytest.fixture()
def env(dataset_dir):
    return VLNCEEnv(dataset_dir, split="train", width=16, height=16, num_views=4, max_steps=5)


def test_a_free_episode_replaces_an_episode_before_its_first_step(env):
    env.reset()
    dataset_episode = env.episode
    start = env.pose
    free = env.start_free("walk past the red sofa and stop next to the fridge", "free-1")
    assert env.free and not env.done and env.episode is free
    assert free.episode_id == "free-1" and free.scene_id == dataset_episode.scene_id
    assert free.instruction == "walk past the red sofa and stop next to the fridge"
    assert np.allclose(free.start_position, start[:3]) and free.start_yaw == pytest.approx(start[3])
    assert np.isnan(free.goal_position).all() and free.success_radius == 0.0
    assert math.isnan(free.geodesic_distance) and len(free.reference_path) == 0
    with pytest.raises(NoGoalError):
        env.oracle()
    with pytest.raises(NoGoalError):
        env.distance_to_goal(start[:3])

    x, y, z, _ = env.pose
    env.step([x + 0.5, y, z])
    env.step([x + 1.0, y, z])
    metrics = env.stop()
    assert metrics.episode_id == "free-1" and metrics.end_reason == "stop" and metrics.steps == 2
    assert not metrics.success and not metrics.oracle_success
    assert all(math.isnan(v) for v in (metrics.navigation_error, metrics.spl, metrics.ndtw,
                                       metrics.sdtw))
    assert metrics.trajectory_length == pytest.approx(
        float(np.linalg.norm(np.diff(env.trajectory, axis=0), axis=1).sum()))
    assert len(metrics.trajectory) == 3


def test_a_free_episode_after_a_stop_starts_where_the_agent_stopped(env):
    env.reset()
    x, y, z, _ = env.pose
    env.step([x + 0.5, y, z])
    env.stop()
    stopped = env.pose
    free = env.start_free("now turn around", "free-2")
    assert np.allclose(free.start_position, stopped[:3]) and env.steps == 0
    assert len(env.trajectory) == 1
    # The step limit applies as in any episode.
    for _ in range(5):
        outcome = env.step([env.pose[0], env.pose[1], env.pose[2]], yaw=env.pose[3] + 0.5)
    assert outcome.done and env.result("max_steps").steps == 5


def test_a_dataset_episode_after_a_free_one_is_scored_again(env):
    env.reset()
    env.start_free("go anywhere", "free-3")
    env.reset()
    assert not env.free and env.oracle() is not None
    assert math.isfinite(env.result("stop").navigation_error)


def test_free_episode_ids_are_marked(env):
    env.reset()
    with pytest.raises(ValueError):
        env.start_free("go", "7")
