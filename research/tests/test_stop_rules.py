"""Stop-rule replay on hand-made traces: first firing decision, runs in a row, missing signals,
the ceiling, and the command line's checks."""

import json
import math

import pytest

from research.stops.stop_rules import (StopRule, calibration, evaluate_rule, first_firing, first_stop,
                                                  load_traces, main, oracle_rate, replay, separation)


def decision(true_m, score, goal_m=math.nan):
    return {"distance_to_goal_m": true_m, "stop_score": score, "predicted_distance_m": 10.0 * score,
            "goal_distance_m": goal_m}


def episode(decisions, final=9.0, trajectory="r0", category="open_area"):
    return {"episode_id": trajectory + str(len(decisions)), "trajectory_id": trajectory,
            "scene_category": category, "success_radius_m": 3.0, "final_distance_m": final,
            "decisions": decisions}


def test_a_rule_stops_at_its_first_firing_decision():
    e = episode([decision(8.0, 0.5), decision(5.0, 0.12), decision(2.0, 0.1), decision(1.0, 0.05)])
    assert first_stop(e["decisions"], StopRule("score", 0.15)) == 1
    assert replay(e, StopRule("score", 0.15))["success"] is False
    assert first_stop(e["decisions"], StopRule("score", 0.15, consecutive=2)) == 2
    assert replay(e, StopRule("score", 0.15, consecutive=2)) == {
        "episode_id": "r04", "trajectory_id": "r0", "scene_category": "open_area", "stopped": True,
        "final_distance_m": 2.0, "success": True, "steps": 2}
    assert first_stop(e["decisions"], StopRule("distance_head_m", 1.1)) == 2


def test_a_rule_that_never_fires_ends_where_the_run_ended():
    e = episode([decision(8.0, 0.5, goal_m=math.nan), decision(2.0, 0.4)], final=1.0)
    assert first_stop(e["decisions"], StopRule("goal_head_m", 5.0)) is None  # NaN never fires
    assert replay(e, StopRule("score", 0.1)) == {
        "episode_id": "r02", "trajectory_id": "r0", "scene_category": "open_area", "stopped": False,
        "final_distance_m": 1.0, "success": True, "steps": 2}


def test_rates_count_episodes_and_routes_and_the_ceiling_any_visit():
    episodes = [episode([decision(2.0, 0.1)], trajectory="a"),
                episode([decision(6.0, 0.1), decision(2.0, 0.5)], trajectory="a", category="narrow"),
                episode([decision(6.0, 0.5)], final=8.0, trajectory="b")]
    result = evaluate_rule(episodes, StopRule("mean_m", 5.0))
    assert result["episodes"] == 3 and result["routes"] == 2 and result["stopped"] == 0
    result = evaluate_rule(episodes, StopRule("score", 0.2))
    assert result["SR"] == pytest.approx(100.0 / 3) and result["SR_low"] < result["SR"] < result["SR_high"]
    assert result["per_category"] == {"narrow": 0.0, "open_area": 50.0}
    assert oracle_rate(episodes) == pytest.approx(200.0 / 3)


def test_bad_rules_and_trace_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="signal"):
        StopRule("magic", 0.1)
    with pytest.raises(ValueError, match="consecutive"):
        StopRule("score", 0.1, consecutive=0)
    stopping = tmp_path / "stopping.json"
    stopping.write_text(json.dumps({"options": {"never_stop": False}, "episodes": [episode([decision(1, 0.1)])]}))
    with pytest.raises(ValueError, match="never-stop"):
        load_traces(stopping)
    with pytest.raises(ValueError, match="readable"):
        load_traces(tmp_path / "missing.json")
    with pytest.raises(SystemExit):
        main([str(stopping)])


def test_the_command_line_writes_the_sweep_and_the_calibration_plot(tmp_path, capsys):
    traces = tmp_path / "stop_traces.json"
    traces.write_text(json.dumps({"options": {"never_stop": True}, "episodes": [
        episode([decision(6.0, 0.5, 6.5), decision(2.0, 0.1, 1.5)]),
        episode([decision(4.0, 0.12, 5.0), decision(2.5, 0.05, 2.0)], trajectory="b")]}))
    assert main([str(traces), "--out", str(tmp_path / "out")]) == 0
    table = (tmp_path / "out" / "stop_rules.md").read_text()
    assert "score < 0.15" in table and "goal_head_m < 2 m x2" in table and "Ceiling" in table
    assert (tmp_path / "out" / "stop_calibration.png").stat().st_size > 1000
    rows = json.loads((tmp_path / "out" / "stop_rules.json").read_text())
    assert rows[0]["SR"] == 100.0 and "score < 0.15" in capsys.readouterr().out


def test_seeds_of_the_same_episodes_are_pooled_and_other_episodes_refused(tmp_path, capsys):
    def write(name, episodes):
        path = tmp_path / name
        path.write_text(json.dumps({"options": {"never_stop": True}, "episodes": episodes}))
        return str(path)

    hit, miss = [decision(2.0, 0.1)], [decision(6.0, 0.1)]
    one = write("seed0.json", [episode(hit, trajectory="a"), episode(miss, trajectory="b")])
    two = write("seed1.json", [episode(hit, trajectory="a"), episode(hit, trajectory="b")])
    assert main([one, two]) == 0
    out = capsys.readouterr().out
    assert "| score < 0.15 | 75.0 (50.0 / 100.0) |" in out and "2 runs pooled" in out
    other = write("other.json", [episode(hit, trajectory="c")])
    with pytest.raises(SystemExit):
        main([one, other])


def test_the_sweep_holds_the_checkpoints_own_rule_whatever_its_mode(tmp_path):
    """A classification-mode checkpoint stops at 1 - p < 0.5, beyond the distance grid; its own
    decisions (policy_stop) are replayed as they are."""
    first = [decision(6.0, 0.45), decision(2.0, 0.4)]
    second = [decision(4.0, 0.3), decision(5.0, 0.2)]
    for d, own in zip(first + second, (False, True, True, False)):
        d["policy_stop"] = own
    traces = tmp_path / "stop_traces.json"
    traces.write_text(json.dumps({"options": {"never_stop": True}, "episodes": [
        episode(first), episode(second, trajectory="b")]}))
    assert main([str(traces), "--out", str(tmp_path / "out")]) == 0
    rows = {r["rule"]: r for r in json.loads((tmp_path / "out" / "stop_rules.json").read_text())}
    assert rows["own rule (the checkpoint's)"]["SR"] == 50.0  # stops at 2.0 m, then at 4.0 m
    assert rows["score < 0.5"]["SR"] == 0.0  # fires at once in both
    without = [decision(6.0, 0.45)]
    assert first_stop(without, StopRule("own", 0.5)) is None
    assert "inside 1, before reaching 0, after leaving 0, motion never reached 1" in (
        tmp_path / "out" / "stop_rules.md").read_text()


def test_first_firing_places_each_episode_relative_to_the_circle():
    rule = StopRule("score", 0.15)
    episodes = [episode([decision(2.0, 0.1)]),                                          # inside
                episode([decision(5.0, 0.1), decision(2.0, 0.5)], trajectory="b"),      # before reaching
                episode([decision(2.0, 0.5), decision(5.0, 0.1)], trajectory="c"),      # after leaving
                episode([decision(5.0, 0.1), decision(6.0, 0.5)], trajectory="d"),      # never reached
                episode([decision(5.0, 0.5), decision(2.0, 0.5)], final=2.5, trajectory="g"),  # ended inside
                episode([decision(2.0, 0.5), decision(5.0, 0.5)], trajectory="e"),      # missed
                episode([decision(5.0, 0.5)], trajectory="f")]                          # never, never
    assert first_firing(episodes, rule) == {
        "inside": 1, "before_reaching": 1, "after_leaving": 1, "motion_never_reached": 1,
        "never_fired_ended_inside": 1, "missed_the_circle": 1, "never_fired_never_reached": 1}


def test_separation_is_the_auroc_of_the_stop_score():
    ordered = [episode([decision(8.0, 0.9), decision(5.0, 0.5), decision(1.0, 0.1)])]
    assert separation(ordered) == pytest.approx(1.0)
    inverted = [episode([decision(8.0, 0.1), decision(1.0, 0.9)])]
    assert separation(inverted) == pytest.approx(0.0)
    tied = [episode([decision(8.0, 0.5), decision(1.0, 0.5)])]
    assert separation(tied) == pytest.approx(0.5)
    assert math.isnan(separation([episode([decision(8.0, 0.5)])]))
    # any signal: the goal head's metres, here in the right order while the score is inverted
    goal = [episode([decision(8.0, 0.1, 6.0), decision(1.0, 0.9, 0.5)])]
    assert separation(goal, "goal_head_m") == pytest.approx(1.0) and separation(goal) == pytest.approx(0.0)
    assert math.isnan(separation(inverted, "goal_head_m"))  # no goal head


def test_calibration_tells_a_head_that_tracks_the_goal_from_one_that_does_not():
    episodes = [episode([decision(8.0, 0.8, 0.5), decision(5.0, 0.5, 0.4), decision(1.0, 0.1, 0.5)]),
                episode([decision(9.0, 0.9, 0.6), decision(2.0, 0.2, 0.3)], trajectory="b")]
    c = calibration(episodes)
    assert c["distance_head_m"]["r"] > 0.99 and c["distance_head_m"]["decisions"] == 5
    assert c["distance_head_m"]["median_near_m"] == pytest.approx(1.5)  # 1.0 and 2.0 m predicted
    assert c["distance_head_m"]["median_far_m"] == pytest.approx(8.5)
    assert abs(c["goal_head_m"]["r"]) < 0.9 and c["goal_head_m"]["median_far_m"] == pytest.approx(0.55)
    assert "goal_head_m" not in calibration([episode([decision(8.0, 0.8), decision(1.0, 0.1)])])


def test_rates_per_kind_of_stop_clause():
    from research.stops.stop_rules import by_landmark_kind

    stops_near = episode([decision(6.0, 0.5), decision(2.0, 0.1)], trajectory="a")
    stops_far = episode([decision(6.0, 0.1), decision(2.0, 0.1)], trajectory="b")
    never_near = episode([decision(6.0, 0.5)], trajectory="c")
    kinds = {stops_near["episode_id"]: "object", stops_far["episode_id"]: "object",
             never_near["episode_id"]: "room"}
    out = by_landmark_kind([stops_near, stops_far, never_near, episode([decision(1.0, 0.1)], trajectory="x")],
                           StopRule("score", 0.15), kinds)
    assert out == {"object": {"episodes": 2, "SR": 50.0, "ceiling": 100.0},
                   "room": {"episodes": 1, "SR": 0.0, "ceiling": 0.0}}


def test_a_landmark_rule_falls_back_to_the_own_stop_until_the_landmark_is_found():
    def d(true_m, goal_m, own):
        return {**decision(true_m, 0.5, goal_m), "policy_stop": own}

    room = episode([d(6.0, 10.0, False), d(2.5, 10.0, True), d(1.0, 10.0, False)])
    fridge = episode([d(6.0, 10.0, False), d(5.0, 6.0, True), d(2.0, 1.0, False)], trajectory="f")
    landmark = StopRule("goal_head_m", 1.5, fallback=True, seen_m=9.0)
    assert first_stop(room["decisions"], landmark) == 1  # never found: the own stop at 2.5 m
    assert first_stop(fridge["decisions"], landmark) == 2  # found at 6 m: only the landmark decides
    assert first_stop(fridge["decisions"], StopRule("own", 0.5)) == 1
    assert "else own until goal_head_m < 9 m" in landmark.name
