import math

import numpy as np
import pytest

from difnav_sim.tasks.metrics import (EpisodeMetrics, aggregate, compute_metrics, dtw_distance,
                                      format_table, navigation_error, ndtw, oracle_success, sdtw,
                                      spl, success, trajectory_length)

L_PATH = [[0, 0, 0], [3, 0, 0], [3, 4, 0]]


def test_trajectory_length_sums_euclidean_steps():
    # |(3,0,0)-(0,0,0)| + |(3,4,0)-(3,0,0)| = 3 + 4 = 7
    assert trajectory_length(L_PATH) == pytest.approx(7.0)
    # one 3-4-5 step in x/z: 5; a single point has length 0
    assert trajectory_length([[0, 0, 0], [3, 0, 4]]) == pytest.approx(5.0)
    assert trajectory_length([[1, 2, 3]]) == 0.0


def test_navigation_error_and_success_euclidean_fallback():
    goal = [3, 6, 0]
    # final (3,4,0) -> goal (3,6,0): 2 m <= 3 m
    assert navigation_error(L_PATH, goal) == pytest.approx(2.0)
    assert success(L_PATH, goal)
    # goal (3,8,0): 4 m > 3 m
    assert not success(L_PATH, [3, 8, 0])
    # exactly 3 m counts as success (<=)
    assert success(L_PATH, [3, 7, 0])


def test_geodesic_distance_callable_is_used():
    # a wall makes the walk twice the straight line: 2 * 2 m = 4 m -> failure
    def around_the_wall(p):
        return 2.0 * float(np.linalg.norm(np.asarray(p) - np.array([3.0, 6.0, 0.0])))

    assert navigation_error(L_PATH, [3, 6, 0], around_the_wall) == pytest.approx(4.0)
    assert not success(L_PATH, [3, 6, 0], around_the_wall)


def test_oracle_success_when_passing_by_the_goal():
    trajectory = [[0, 0, 0], [0, 5, 0], [0, 10, 0]]
    goal = [0, 6, 0]
    # final distance |10-6| = 4 > 3: no success; at (0,5,0) the distance is 1 <= 3: oracle success
    assert not success(trajectory, goal)
    assert oracle_success(trajectory, goal)
    assert not oracle_success(trajectory, [20, 0, 0])


def test_spl_cases():
    # success, d0 = 5, TL = 7: 5 / max(5, 7) = 0.714...
    assert spl(True, 5.0, 7.0) == pytest.approx(5.0 / 7.0)
    # shorter than the geodesic (cut a corner within the radius): 5 / max(5, 4) = 1
    assert spl(True, 5.0, 4.0) == pytest.approx(1.0)
    assert spl(False, 5.0, 5.0) == 0.0
    with pytest.raises(ValueError):
        spl(True, -1.0, 2.0)


def test_dtw_and_ndtw_hand_computed():
    query = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    reference = [[0, 0, 0], [2, 0, 0]]
    # cost c[i][j] = |q_i - r_j|: [[0, 2], [1, 1], [2, 0]]
    # D[0,0]=0, D[0,1]=0+2=2, D[1,0]=0+1=1, D[1,1]=1+min(2,0,1)=1, D[2,0]=1+2=3, D[2,1]=0+min(1,1,3)=1
    assert dtw_distance(query, reference) == pytest.approx(1.0)
    # nDTW = exp(-1 / (len(reference)=2 * 3)) = exp(-1/6) = 0.8465
    assert ndtw(query, reference) == pytest.approx(math.exp(-1.0 / 6.0))
    # identical paths: DTW 0, nDTW 1
    assert ndtw(reference, reference) == pytest.approx(1.0)
    # parallel path 1 m to the side, 2 points each: DTW = 1 + 1 = 2, nDTW = exp(-2/6)
    assert ndtw([[0, 1, 0], [2, 1, 0]], reference) == pytest.approx(math.exp(-2.0 / 6.0))
    assert sdtw(True, 0.5) == 0.5 and sdtw(False, 0.5) == 0.0


def test_compute_metrics_and_to_dict():
    m = compute_metrics(L_PATH, [3, 6, 0], [[0, 0, 0], [3, 0, 0], [3, 4, 0], [3, 6, 0]], 5.0,
                        episode_id="7", scene_category="open_area", collisions=2, steps=2)
    assert m.success and m.oracle_success
    assert m.trajectory_length == pytest.approx(7.0)
    assert m.spl == pytest.approx(5.0 / 7.0)
    # DTW: the three trajectory points match the first three reference points (0 each) and the
    # reference's last point (3,6,0) is matched to (3,4,0) at cost 2 -> DTW 2, nDTW = exp(-2/(4*3))
    assert m.ndtw == pytest.approx(math.exp(-2.0 / 12.0))
    assert m.sdtw == pytest.approx(m.ndtw)
    d = m.to_dict()
    assert d["collisions"] == 2 and d["episode_id"] == "7" and d["trajectory"][-1] == [3.0, 4.0, 0.0]


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match="trajectory"):
        trajectory_length([[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="NaN"):
        trajectory_length([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(ValueError, match="goal"):
        navigation_error(L_PATH, [1, 2])


def _row(category, succeeded, spl_value):
    return EpisodeMetrics(episode_id="e", scene_id="s", scene_category=category, end_reason="stop",
                          success=succeeded, oracle_success=True, trajectory_length=4.0,
                          navigation_error=1.0, spl=spl_value, ndtw=0.5, sdtw=0.5 * succeeded,
                          collisions=1, steps=3)


def test_aggregate_means_per_category():
    table = aggregate([_row("open_area", True, 0.8), _row("open_area", False, 0.0),
                       _row("stairs", True, 1.0)])
    # all: SR (1 + 0 + 1) / 3, SPL (0.8 + 0 + 1.0) / 3 = 0.6
    assert table["all"]["episodes"] == 3
    assert table["all"]["success"] == pytest.approx(2.0 / 3.0)
    assert table["all"]["spl"] == pytest.approx(0.6)
    # open_area: SR 1/2, SPL 0.4, SDTW (0.5 + 0) / 2 = 0.25
    assert table["open_area"]["success"] == pytest.approx(0.5)
    assert table["open_area"]["spl"] == pytest.approx(0.4)
    assert table["open_area"]["sdtw"] == pytest.approx(0.25)
    assert table["stairs"]["episodes"] == 1
    text = format_table(table)
    assert "open_area" in text and "66.7" in text
