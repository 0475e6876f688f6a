"""evaluate through the real graph on a tiny split: files, table and pictures."""

import json

from difnav_policy.cli.evaluate import main


def test_evaluate_writes_results_table_and_pictures(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(["--checkpoint", str(tiny_checkpoint), "--dataset", str(tiny_dataset),
                 "--split", "val_seen", "--per-category", "1", "--max-steps", "3",
                 "--plots", "1", "--out", str(out)])
    assert code == 0
    rows = json.loads((out / "episodes.json").read_text())
    assert len(rows) == 3 and {r["scene_category"] for r in rows} == {"open_area", "narrow_space", "stairs"}
    for row in rows:
        assert row["steps"] <= 3 and row["end_reason"] in ("stop", "max_steps")
        assert row["trajectory_length"] >= 0
    table = (out / "summary.md").read_text()
    assert "| stairs |" in table and "SPL" in table
    assert (out / "episodes.csv").exists()
    assert len(list(out.glob("episode_*.png"))) == 1
    assert "| all |" in capsys.readouterr().out


def test_evaluate_robot_runs_the_robot_stack_and_writes_the_same_columns(
        tiny_dataset, tiny_checkpoint, tmp_path):
    """`evaluate --robot RIG`: robot-mode simulator + panorama_assembler + asynchronous navigator
    + waypoint_follower, four processes in simulated time; the same episodes.csv as lock-step."""
    import csv

    lockstep, robot = tmp_path / "lockstep", tmp_path / "robot"
    common = ["--checkpoint", str(tiny_checkpoint), "--dataset", str(tiny_dataset),
              "--split", "val_seen", "--episodes", "1", "--max-steps", "2", "--plots", "0"]
    assert main([*common, "--out", str(lockstep)]) == 0
    assert main([*common, "--robot", "rotate", "--param", "navigator.arrival_tolerance:=0.1",
                 "--out", str(robot)]) == 0
    with open(lockstep / "episodes.csv") as a, open(robot / "episodes.csv") as b:
        header, rows = next(csv.reader(a)), list(csv.DictReader(b))
    assert list(rows[0]) == header and len(rows) == 1
    assert rows[0]["end_reason"] in ("stop", "max_steps") and int(rows[0]["steps"]) <= 2
    meta = json.loads((robot / "summary.json").read_text())
    assert meta["robot"] == "rotate"
    for name in ("simulator", "panorama_assembler", "navigator", "waypoint_follower"):
        log = (robot / "logs" / f"{name}.log").read_text()
        assert "Traceback" not in log, (name, log[-2000:])
    assert "turn 1:" in (robot / "logs" / "panorama_assembler.log").read_text()
    assert "a waypoint is reached within 0.10 m" in (robot / "logs" / "navigator.log").read_text()


def test_evaluate_robot_refuses_a_bound():
    assert main(["--agent", "forward", "--robot", "four_cameras"]) == 2


def test_evaluate_refuses_a_malformed_or_misplaced_param(capsys):
    from difnav_policy.cli.evaluate import parse_node_params

    assert parse_node_params(["navigator.arrival_tolerance:=0.1", "simulator.seed:=3",
                              "navigator.sensor_reliability:=reliable"]) == {
        "navigator": {"arrival_tolerance": 0.1, "sensor_reliability": "reliable"},
        "simulator": {"seed": 3}}
    for bad, message in ((["--param", "arrival_tolerance:=0.1"], "is not NODE.NAME:=VALUE"),
                         (["--param", "navigator.x=1"], "is not NODE.NAME:=VALUE"),
                         (["--param", "waypoint_follower.goal_tolerance:=0.1"],
                          "no node waypoint_follower in this evaluation"),
                         (["--robot", "four_cameras", "--param", "baseline.kind:=random"],
                          "no node baseline")):
        assert main(bad) == 2
        assert message in capsys.readouterr().err
