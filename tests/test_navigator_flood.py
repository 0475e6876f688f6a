"""A stream of panoramas faster than the navigator decides (30 Hz for a few seconds, from a
publisher process, as a robot's camera driver would send them): the navigator decides on the
newest panorama each time, never twice on one, and builds no queue of stale decisions. The 60 s
version with real-size panoramas is `python -m difnav_policy.graph.bench flood`."""

import json

import pytest

from difnav_policy.graph import bench


@pytest.mark.parametrize("sensor_qos", [False, True], ids=["reliable", "sensor_qos"])
def test_a_flood_is_decided_newest_first_without_a_backlog(tiny_checkpoint, tmp_path, sensor_qos):
    out = tmp_path / "flood.json"
    argv = ["flood", "--seconds", "4", "--rate", "30", "--width", "32", "--drain", "2",
            "--checkpoint", str(tiny_checkpoint), "--json", str(out), "--out", str(tmp_path / "run")]
    if sensor_qos:
        argv.append("--sensor-qos")
    assert bench.main(argv) == 0
    r = json.loads(out.read_text())
    assert r["panoramas_sent"] >= 30
    assert 1 <= r["decisions"] <= r["panoramas_received"] <= r["panoramas_sent"]
    assert r["repeated_panoramas"] == 0
    # No queue: what a decision used was the newest panorama at hand when the previous one ended
    # (a depth-5 reader works through up to 4 older ones), and at most the one decision on the
    # last panorama comes after the stream.
    assert r["queued_behind"]["max"] <= 1, r
    assert r["decisions_after_stream_end"] <= 1, r
    assert r["navigator_rss_mb"]["samples"] >= 2
