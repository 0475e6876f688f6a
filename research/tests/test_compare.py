"""The paired route-level comparison on hand-made traced runs: counts checked by hand, the
bootstrap interval around a sure difference, the ceiling kept apart from the stop, and the
refusal of runs that do not pair."""

import json

import pytest

from research.stops.compare import compare, main


def episode(eid, route, stops_inside, reaches=True, category="open_area"):
    """Two decisions: the first 5 m away, the second 1 m away (or 4 m when the motion never
    reaches); the own rule fires at the second decision only when stops_inside."""
    near = 1.0 if reaches else 4.0
    decisions = [{"step": 0, "distance_to_goal_m": 5.0, "policy_stop": False},
                 {"step": 1, "distance_to_goal_m": near, "policy_stop": stops_inside}]
    return {"episode_id": eid, "trajectory_id": route, "scene_category": category, "success_radius_m": 3.0,
            "final_distance_m": 6.0, "decisions": decisions}


def run(successes, reaches=None):
    """successes[r][i]: instruction i of route r succeeds; three instructions per route."""
    reaches = reaches or [[True] * len(s) for s in successes]
    return [episode(f"{r}-{i}", f"route{r}", ok, reach)
            for r, (row, reach_row) in enumerate(zip(successes, reaches)) for i, (ok, reach) in
            enumerate(zip(row, reach_row))]


def test_counts_by_route_and_by_episode():
    a = run([[True, False, False], [True, True, True], [False, False, False], [True, False, True]])
    b = run([[True, True, True], [True, True, False], [False, False, False], [True, False, True]])
    r = compare([a], [b], resamples=200)
    assert (r["episodes"], r["routes"], r["runs"]) == (12, 4, 1)
    assert r["SR"] == pytest.approx([100 * 6 / 12, 100 * 7 / 12])
    assert r["SR_delta"] == pytest.approx(100 / 12)
    assert (r["episodes_won"], r["episodes_lost"]) == (2, 1)
    assert (r["routes_better"], r["routes_worse"], r["routes_tied"]) == (1, 1, 2)
    assert r["sign_test_p"] == pytest.approx(1.0)
    assert r["ceiling"] == pytest.approx([100.0, 100.0]) and r["ceiling_delta"] == 0.0


def test_a_sure_difference_has_an_interval_away_from_zero_and_the_ceiling_separates_motion():
    routes = 20
    a = run([[False] * 3] * routes, reaches=[[False] * 3] * routes)
    b = run([[True] * 3] * routes)
    r = compare([a, a], [b, b], resamples=500)
    assert r["SR_delta"] == pytest.approx(100.0)
    assert r["SR_delta_interval"] == pytest.approx([100.0, 100.0])
    assert r["ceiling_delta"] == pytest.approx(100.0)
    assert r["routes_better"] == routes and r["sign_test_p"] < 1e-5
    assert (r["episodes_won"], r["episodes_lost"]) == (2 * 3 * routes, 0)
    mixed = run([[True] * 3] * 10 + [[False] * 3] * 10)
    low, high = compare([a], [mixed], resamples=2000)["SR_delta_interval"]
    assert 20 < low < 50 < high < 80  # half the routes: 50 points, resampled by route


def test_runs_that_do_not_pair_are_refused(tmp_path, capsys):
    a = run([[True, False, True]])
    with pytest.raises(ValueError, match="as many runs"):
        compare([a, a], [a])
    with pytest.raises(ValueError, match="different episodes"):
        compare([a], [run([[True, False]])])
    for name, trace in (("a.json", a), ("b.json", run([[True, True, True]]))):
        (tmp_path / name).write_text(json.dumps({"options": {"never_stop": True}, "episodes": trace}))
    assert main(["--a", str(tmp_path / "a.json"), "--b", str(tmp_path / "b.json"), "--resamples", "50",
                 "--names", "old", "new", "--out", str(tmp_path / "out")]) == 0
    assert "new - old" in (tmp_path / "out" / "compare.md").read_text()
    assert json.loads((tmp_path / "out" / "compare.json").read_text())["episodes_won"] == 1
    with pytest.raises(SystemExit):
        main(["--a", str(tmp_path / "a.json"), "--b", str(tmp_path / "missing.json")])
    assert "missing.json" in capsys.readouterr().err


def test_rule_b_replays_the_same_traces_with_another_stop(tmp_path, capsys):
    """A goal head that reads 0.5 m at the second decision of every episode: replayed with a goal
    rule, the same traces succeed everywhere the motion arrives, against the own stop's half."""
    a = run([[True, False, True], [False, False, True]], reaches=[[True, True, True], [True, False, True]])
    for e in a:
        for d in e["decisions"]:
            d["goal_distance_m"] = 0.5 if d["step"] == 1 else 6.0
    path = tmp_path / "traces.json"
    path.write_text(json.dumps({"options": {"never_stop": True}, "episodes": a}))
    assert main(["--a", str(path), "--b", str(path), "--rule-b", "goal_head_m", "1.0", "1",
                 "--resamples", "100"]) == 0
    out = capsys.readouterr().out
    assert "A: own rule (the checkpoint's), B: goal_head_m < 1 m" in out
    assert "| SR | 50.0 | 83.3 | +33.3 |" in out
    with pytest.raises(SystemExit):
        main(["--a", str(path), "--b", str(path), "--rule-b", "nonsense", "1.0", "1"])
    # found at every decision (6 m is below 7 m): the fallback never takes over, the same episodes
    assert main(["--a", str(path), "--b", str(path), "--rule-b", "goal_head_m", "1.0", "1",
                 "--rule-b-fallback", "7", "--resamples", "100"]) == 0
    out = capsys.readouterr().out
    assert "goal_head_m < 1 m, else own until goal_head_m < 7 m" in out and "| SR | 50.0 | 83.3 | +33.3 |" in out
    with pytest.raises(SystemExit):
        main(["--a", str(path), "--b", str(path), "--rule-b-fallback", "7"])
