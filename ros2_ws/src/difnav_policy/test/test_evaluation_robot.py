"""evaluation.robot without ROS: the wall-clock allowance of a robot episode."""


def test_a_robot_episode_gets_wall_time_for_its_simulated_budget():
    from difnav_policy.evaluation.robot import RIGS, episode_timeout

    # rotate: 75 decisions of 12 s of simulated time each, at a third of real time
    assert episode_timeout("rotate", {}, 0, 600.0) == 3.0 * 75 * RIGS["rotate"].seconds_per_step
    assert episode_timeout("rotate", {"max_steps": 10}, 0, 600.0) == 600.0  # the floor stays
    assert episode_timeout("four_cameras", {}, 3, 5000.0) == 5000.0
    assert episode_timeout("four_cameras", {}, 100, 0.0) == 3.0 * 100 * RIGS["four_cameras"].seconds_per_step
