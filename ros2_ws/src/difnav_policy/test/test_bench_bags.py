"""The bag benchmark writes each variant, checks its round trip and prints MB per decision."""

import json

import pytest

from difnav_policy.bench_bags import Variant, main
from difnav_policy.data.bags import write_episode_record

from test_bags import make_smooth_record


def test_variant_parse():
    assert Variant.parse("none") == Variant("none", "none", None, "32FC1")
    assert Variant.parse("zstd:9/16UC1") == Variant("zstd:9/16UC1", "zstd", 9, "16UC1")
    assert Variant.parse("zstd") == Variant("zstd", "zstd", None, "32FC1")
    for bad in ("lz4", "none:3"):
        with pytest.raises(ValueError, match="variant"):
            Variant.parse(bad)


def test_bench_bags_prints_mb_per_decision(tmp_path, capsys):
    bags = tmp_path / "bags"
    for seed in range(2):
        record = make_smooth_record(seed, decisions=3)
        for d in record.decisions:  # 16UC1 holds finite depth only
            d.depth[~(d.depth == d.depth) | (abs(d.depth) == float("inf"))] = 10.0
        write_episode_record(bags / f"ep{seed}", record, compression="none")
    out_json = tmp_path / "rows.json"
    assert main([str(bags), "--variants", "none,zstd:3,zstd:3/16UC1", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "MB/decision" in out and "zstd:3/16UC1" in out
    rows = json.loads(out_json.read_text())
    assert [r["variant"] for r in rows] == ["none", "zstd:3", "zstd:3/16UC1"]
    assert all(r["decisions"] == 6 and r["bags"] == 2 for r in rows)
    assert rows[0]["ratio"] == 1.0 and rows[1]["ratio"] > 1.5
    assert rows[1]["max_depth_error_m"] == 0.0 and 0 < rows[2]["max_depth_error_m"] <= 0.0005 + 1e-6
