"""The per-round DAgger table on hand-made traced runs: per-round SR and ceiling with route
intervals, each round against the one before, the last against the first, and the refusals."""

import json

import pytest

from research.stops.rounds import main, route_intervals, rounds_table


def episode(eid, route, stops_inside, reaches=True, category="open_area"):
    """Two decisions, the second 1 m from the goal (4 m when the motion never reaches); the own
    rule fires there only when stops_inside."""
    decisions = [{"step": 0, "distance_to_goal_m": 5.0, "policy_stop": False},
                 {"step": 1, "distance_to_goal_m": 1.0 if reaches else 4.0, "policy_stop": stops_inside}]
    return {"episode_id": eid, "trajectory_id": route, "scene_category": category, "success_radius_m": 3.0,
            "final_distance_m": 6.0, "decisions": decisions}


def run(successes, reaches=True):
    return [episode(f"{r}-{i}", f"route{r}", ok, reaches, "stairs" if r % 2 else "open_area")
            for r, row in enumerate(successes) for i, ok in enumerate(row)]


def test_every_round_against_the_one_before_and_the_last_against_bc(tmp_path, capsys):
    routes = 10
    bc = run([[False] * 3] * routes, reaches=False)                    # SR 0, ceiling 0
    r1 = run([[True] * 3] * 5 + [[False] * 3] * 5)                     # SR 50, ceiling 100
    r2 = run([[True] * 3] * 5 + [[True, False, False]] * 5)            # SR 66.7
    table = rounds_table([("BC", [bc, bc]), ("R1", [r1, r1]), ("R2", [r2, r2])], resamples=500)
    sr = [row["SR"][0] for row in table["rounds"]]
    assert sr == pytest.approx([0.0, 50.0, 100 * 20 / 30])
    assert [row["ceiling"][0] for row in table["rounds"]] == pytest.approx([0.0, 100.0, 100.0])
    low, high = table["rounds"][1]["SR"][1:]
    assert 10 < low < 50 < high < 90  # half the routes succeed: resampled by route, not episode
    assert table["rounds"][0]["SR"][1:] == [0.0, 0.0]
    assert "against_previous" not in table["rounds"][0]
    step = table["rounds"][2]["against_previous"]
    assert step["SR_delta"] == pytest.approx(100 * 5 / 30)
    assert (step["routes_better"], step["routes_worse"], step["routes_tied"]) == (5, 0, 5)
    assert table["last_against_first"]["SR_delta"] == pytest.approx(sr[2])
    # routes 0, 2, 4... are open_area; R1 succeeds on routes 0-4
    assert table["rounds"][1]["per_category"] == pytest.approx({"open_area": 60.0, "stairs": 40.0})
    assert (table["episodes"], table["routes"], table["runs"]) == (30, 10, 2)

    paths = {}
    for name, runs in (("bc", bc), ("r1", r1), ("r2", r2)):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps({"options": {"never_stop": True}, "episodes": runs}))
    assert main(["--round", "BC", str(paths["bc"]), "--round", "R1", str(paths["r1"]), "--round", "R2",
                 str(paths["r2"]), "--resamples", "50", "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "| R2 | 66.7" in printed and "R2 against BC: +66.7" in printed
    assert json.loads((tmp_path / "out" / "rounds.json").read_text())["rounds"][2]["round"] == "R2"
    assert (tmp_path / "out" / "rounds.png").stat().st_size > 0


def test_rounds_that_do_not_pair_are_refused(tmp_path, capsys):
    one = run([[True, False, True]])
    with pytest.raises(ValueError, match="at least two rounds"):
        rounds_table([("BC", [one])])
    with pytest.raises(ValueError, match="repeat"):
        rounds_table([("BC", [one]), ("BC", [one])])
    with pytest.raises(ValueError, match="round R1 against round BC: the runs hold different episodes"):
        rounds_table([("BC", [one]), ("R1", [run([[True, False]])])])
    with pytest.raises(ValueError, match="as many runs"):
        rounds_table([("BC", [one, one]), ("R1", [one])])
    assert route_intervals([one])["SR"][0] == pytest.approx(100 * 2 / 3)
    with pytest.raises(SystemExit):
        main(["--round", "BC", "--round", "R1", str(tmp_path / "x.json")])
    assert "a name and at least one" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--round", "BC", str(tmp_path / "missing.json"), "--round", "R1", str(tmp_path / "x.json")])
    assert "missing.json" in capsys.readouterr().err
