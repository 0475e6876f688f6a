"""The bounds (oracle, random, forward-only) in the navigator's place, through the real graph."""

import json

import pytest

from difnav_policy.cli.evaluate import main
from difnav_policy.evaluation.evaluate import evaluate


def test_oracle_bound_succeeds_on_every_episode(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "oracle"
    code = main(["--agent", "oracle", "--dataset", str(tiny_dataset), "--split", "val_seen",
                 "--per-category", "1", "--width", "32", "--height", "32", "--plots", "1",
                 "--out", str(out)])
    assert code == 0
    rows = json.loads((out / "episodes.json").read_text())
    assert {r["scene_category"] for r in rows} == {"open_area", "narrow_space", "stairs"}
    assert all(r["end_reason"] == "stop" and r["success"] for r in rows), rows
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent"] == "oracle" and summary["checkpoint"] is None
    assert summary["summary"]["all"]["SR"] == pytest.approx(100.0)
    assert summary["failures"] == []
    assert len(list(out.glob("episode_*.png"))) == 1
    assert "| all |" in capsys.readouterr().out


def test_forward_and_random_bounds_run_and_end(tiny_dataset, tmp_path):
    forward = evaluate(None, tiny_dataset, "val_seen", tmp_path / "forward", per_category=1,
                       plots=0, agent="forward", width=32, height=32,
                       node_params={"baseline": {"stop_after": 2}})
    rows = json.loads((tmp_path / "forward" / "episodes.json").read_text())
    assert len(rows) == 3 and forward["all"]["SR"] <= 100.0
    assert all(r["end_reason"] == "stop" and r["steps"] == 2 for r in rows), rows

    evaluate(None, tiny_dataset, "val_seen", tmp_path / "random", limit=1, plots=0,
             agent="random", width=32, height=32, max_steps=4,
             node_params={"baseline": {"stop_probability": 0.0}})
    rows = json.loads((tmp_path / "random" / "episodes.json").read_text())
    assert len(rows) == 1 and rows[0]["end_reason"] == "max_steps" and rows[0]["steps"] == 4


def test_wrong_agent_or_parameters_exit_with_code_2(tiny_dataset, tmp_path, processes):
    assert main(["--agent", "oracle", "--width", "0", "--dataset", str(tiny_dataset),
                 "--out", str(tmp_path)]) == 2
    with pytest.raises(ValueError, match="unknown agent 'greedy'"):
        evaluate(None, tiny_dataset, "val_seen", tmp_path, agent="greedy")
    for args in (["-p", "kind:=greedy"], ["-p", "kind:=random", "-p", "stop_probability:=2.0"]):
        proc = processes.ros2_run("baseline", "difnav_policy", "baseline", "--ros-args", *args)
        assert proc.wait(30) == 2
        assert "baseline: cannot start:" in processes.log("baseline")
