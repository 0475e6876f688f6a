"""Evaluation reporting: route-balanced episode choice and Wilson intervals."""

from types import SimpleNamespace

import pytest

from difnav_policy.episodes import route_balanced
from difnav_policy.evaluation.report import markdown_table, summarise, wilson_interval


def _episode(i, route, category):
    return SimpleNamespace(episode_id=str(i), trajectory_id=str(route), scene_category=category)


def test_route_balanced_takes_one_instruction_per_route_before_a_second():
    # 3 instructions per route stored in a row, as the datasets store them.
    episodes = [_episode(3 * r + k, r, "open_area" if r < 3 else "stairs") for r in range(6) for k in range(3)]
    order = route_balanced(episodes)
    assert sorted(e.episode_id for e in order) == sorted(e.episode_id for e in episodes)
    first = order[:6]
    assert len({e.trajectory_id for e in first}) == 6  # every route once
    assert [e.scene_category for e in order[:4]] == ["open_area", "stairs", "open_area", "stairs"]
    open_area = [e for e in order if e.scene_category == "open_area"]
    assert [e.trajectory_id for e in open_area[:4]] == ["0", "1", "2", "0"]
    assert [int(e.episode_id) % 3 for e in open_area] == [0, 0, 0, 1, 1, 1, 2, 2, 2]


def test_wilson_interval_matches_the_textbook_values():
    low, high = wilson_interval(5, 24)
    assert low == pytest.approx(0.0924, abs=1e-3) and high == pytest.approx(0.4047, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    low, high = wilson_interval(0, 10)
    assert high == pytest.approx(0.2775, abs=1e-3)


def test_summary_counts_routes_and_prints_intervals():
    rows = []
    for i in range(6):
        rows.append({"episode_id": str(i), "trajectory_id": str(i // 3), "scene_category": "open_area",
                     "trajectory_length": 5.0, "navigation_error": 1.0, "oracle_success": 1.0,
                     "success": float(i % 2), "spl": 0.5, "ndtw": 0.5, "sdtw": 0.2, "collisions": 0})
    summary = summarise(rows)
    assert summary["all"]["routes"] == 2 and summary["all"]["episodes"] == 6
    assert summary["all"]["SR"] == pytest.approx(50.0)
    assert summary["all"]["SR_low"] < 50.0 < summary["all"]["SR_high"]
    assert summary["all"]["OSR_high"] == pytest.approx(100.0)
    table = markdown_table(summary)
    assert "| routes |" in table and "50.0 [19, 81]" in table


def test_comparison_table_and_cli(tmp_path, capsys):
    import json

    from difnav_policy.cli.report import main
    from difnav_policy.evaluation.report import comparison_table, write_results

    def rows(successes):
        return [{"episode_id": str(i), "trajectory_id": str(i), "scene_category": category,
                 "trajectory_length": 5.0, "navigation_error": 1.0, "oracle_success": 1.0,
                 "success": float(i < successes), "spl": 0.5, "ndtw": 0.5, "sdtw": 0.2, "collisions": 1}
                for category in ("open_area", "stairs") for i in range(4)]

    for label, successes in (("bc", 1), ("round1", 3)):
        write_results(tmp_path / label, rows(successes), summarise(rows(successes)))
    table = comparison_table({"bc": summarise(rows(1)), "round1": summarise(rows(3))})
    assert "| SR open_area | SR stairs |" in table
    assert "| round1 | 8 | 4 | 75.0 [41, 93] |" in table
    out = tmp_path / "rounds.md"
    assert main([f"bc={tmp_path / 'bc'}", f"round1={tmp_path / 'round1'}", "--out", str(out)]) == 0
    assert out.read_text().strip() == capsys.readouterr().out.strip()
    for bad in (["nolabel"], [f"x={tmp_path / 'missing'}"]):
        with pytest.raises(SystemExit):
            main(bad)
    assert json.loads((tmp_path / "bc" / "summary.json").read_text())["summary"]["all"]["SR"] == 25.0


def test_paired_comparison_on_common_episodes(tmp_path, capsys):
    from difnav_policy.cli.report import main
    from difnav_policy.evaluation.report import common_episodes, paired_difference, write_results

    def rows(ids, success):
        # three instructions per route: episode i is route i // 3
        return [{"episode_id": str(i), "trajectory_id": str(i // 3), "scene_category": "stairs",
                 "trajectory_length": 5.0, "navigation_error": 1.0, "oracle_success": 1.0,
                 "success": bool(success(i)), "spl": 0.5, "ndtw": 0.5, "sdtw": 0.2,
                 "collisions": float(i % 2)} for i in ids]

    base = rows(range(12), lambda i: i < 6)          # routes 0, 1 succeed, routes 2, 3 fail
    subset = rows(range(6, 12), lambda i: True)       # only routes 2 and 3, both now succeed
    common = common_episodes({"lockstep": base, "robot": subset})
    assert [r["episode_id"] for r in common["lockstep"]] == [str(i) for i in range(6, 12)]
    diff = paired_difference(common["lockstep"], common["robot"])
    assert diff["difference"] == 100.0 and diff["routes"] == 2 and diff["episodes"] == 6
    assert diff["low"] == diff["high"] == 100.0   # every route differs alike
    mixed = paired_difference(base, rows(range(12), lambda i: i < 3 or i >= 9))
    assert mixed["difference"] == 0.0 and mixed["low"] < 0.0 < mixed["high"] and mixed["routes"] == 4
    with pytest.raises(ValueError):
        paired_difference(base, rows(range(20, 23), lambda i: True))

    for label, data in (("lockstep", base), ("robot", subset)):
        write_results(tmp_path / label, data, summarise(data))
    out = tmp_path / "paired.md"
    assert main(["--common", f"lockstep={tmp_path / 'lockstep'}", f"robot={tmp_path / 'robot'}",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| robot | 6 | 2 | +100.0 [+100.0, +100.0] | +0.00 [+0.00, +0.00] |" in printed
    assert "| lockstep | 6 | 2 | 0.0 [0, 39] |" in printed and out.read_text().strip() == printed.strip()
    for bad in ([f"lockstep={tmp_path / 'lockstep'}"], ["--common", "x", "y"],
                [f"a={tmp_path / 'lockstep'}", f"b={tmp_path / 'missing'}"]):
        with pytest.raises(SystemExit):
            main(["--common", *bad] if bad[0] != "--common" else bad)
