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
