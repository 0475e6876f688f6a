"""The ablation script end to end on the tiny dataset: demonstrations, training, evaluation through
the real graph, per-family tables and charts, and a rerun that reuses every result."""

import json
import re

import pytest

from difnav_policy.experiments import ablations
from difnav_policy.experiments.ablations import FAMILIES, PAPER, main, variant_config
from difnav_policy.model.config import load_config

from conftest import TINY_SIZE

# The tiny_checkpoint fixture's config: 32x32 views, small encoders.
TINY_CONFIG = {"rgb_hw": [TINY_SIZE, TINY_SIZE], "depth_hw": [TINY_SIZE, TINY_SIZE],
               "rgb_input_size": TINY_SIZE, "depth_input_size": 32, "hidden_size": 64,
               "down_dims": [32, 64, 128], "instruction_layers": 1, "cross_modal_layers": 1,
               "panorama_layers": 1}


def table_rows(markdown):
    return [line for line in markdown.splitlines()
            if line.startswith("| ") and not line.startswith("| variant")]


def test_stop_and_head_ablations_write_tables_and_charts(tiny_dataset, tmp_path, monkeypatch):
    monkeypatch.setenv("DIFNAV_FEATURE_CACHE", str(tmp_path / "features"))
    base = tmp_path / "tiny.json"
    base.write_text(json.dumps(TINY_CONFIG))
    out = tmp_path / "ablations"

    def argv(max_steps=3):
        return ["--dataset", str(tiny_dataset), "--base-config", str(base), "--families", "stop",
                "head", "--out", str(out), "--demo-episodes", "2", "--steps", "3",
                "--eval-per-category", "1", "--max-steps", str(max_steps), "--plots", "0",
                "--num-threads", "1", "--timeout", "60"]

    assert main(argv()) == 0

    assert len(list_bags(out)) == 2
    # distance stop and diffusion head are both the base config: one model serves both.
    assert len(list((out / "models").glob("*/checkpoint.pt"))) == 5
    combined = (out / "ablations.md").read_text()
    for family in ("stop", "head"):
        assert (out / f"{family}.png").stat().st_size > 1000
        rows = table_rows((out / f"{family}.md").read_text())
        assert [r.split("|")[1].strip() for r in rows] == list(FAMILIES[family])
        for row in rows:
            cells = [c.strip() for c in row.strip("|").split("|")]
            sr, spl, osr, ne, ndtw = map(float, cells[1:6])
            assert 0 <= sr <= osr <= 100 and 0 <= spl <= sr and ne >= 0 and 0 <= ndtw <= 100
            paper = PAPER[family].get(cells[0])
            assert cells[6:] == ([f"{paper['SR']:.1f}", f"{paper['SPL']:.1f}"] if paper else ["-", "-"])
        assert all(row in combined for row in rows)
    assert "| regression |" in combined and re.search(r"\| regression \|.*\| - \| - \|", combined)
    stop = json.loads((out / "results" / "stop" / "classification.json").read_text())
    assert stop["spec"]["config"]["stop_mode"] == "classification"
    assert stop["eval"]["all"]["episodes"] >= 1
    assert set(stop["eval"]) <= {"open_area", "narrow_space", "stairs", "all"}

    # A rerun finds every result and starts nothing (no stack, no training).
    def fail(*args, **kwargs):
        raise AssertionError("rerun should reuse the stored results")

    monkeypatch.setattr(ablations, "evaluate", fail)
    monkeypatch.setattr(ablations, "train_round", fail)
    monkeypatch.setattr(ablations, "collect", fail)
    assert main(argv()) == 0
    # Other settings than the stored results' are refused rather than mixed into one table.
    with pytest.raises(ValueError, match="other settings"):
        main(argv(max_steps=4))


def list_bags(out):
    from difnav_policy.data.bags import list_episode_bags

    return list_episode_bags(out / "demos")


def test_variant_configs_override_the_base_and_unknown_variants_are_refused(tmp_path):
    base = load_config("cpu")
    for family, variants in FAMILIES.items():
        for variant in variants:
            variant_config(base, family, variant, ablations.default_variants_dir())
    spacing = variant_config(base, "spacing", "0.25", ablations.default_variants_dir())
    assert spacing.waypoint_spacing == 0.25 and spacing.hidden_size == base.hidden_size
    sparse = variant_config(base, "history", "sparse_4", ablations.default_variants_dir())
    assert (sparse.history_form, sparse.sparse_stride) == ("sparse", 4)
    with pytest.raises(ValueError, match="unknown ablation variant"):
        variant_config(base, "stop", "never", ablations.default_variants_dir())
    (tmp_path / "head-regression.json").write_text(json.dumps({"action_head": "transformer"}))
    with pytest.raises(ValueError, match="action_head"):
        variant_config(base, "head", "regression", tmp_path)
    with pytest.raises(ValueError, match="no override file"):
        variant_config(base, "head", "diffusion", tmp_path)
