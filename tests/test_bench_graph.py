"""graph.bench: the closed-loop and DAgger benchmarks run on tiny settings, the navigator's
decision trace parses, and env.sh applies the project's Fast DDS profile (unless one is set)."""

import json
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

from difnav_policy.graph import bench

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "ros2_ws" / "src" / "difnav_common" / "config" / "fastdds_large_messages.xml"


def test_loop_bench_reports_rate_latency_and_delivery(tiny_dataset, tiny_checkpoint, tmp_path,
                                                      capsys):
    out = tmp_path / "loop.json"
    # No warm-up episode: the first decision (compiling) may be slow on a busy machine.
    code = bench.main(["loop", "--width", "32", "--episodes", "1", "--warmup-episodes", "0",
                       "--max-steps", "3", "--stall-timeout", "600",
                       "--checkpoint", str(tiny_checkpoint), "--dataset", str(tiny_dataset),
                       "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())
    assert result["episodes"] == 1 and result["stalled_episodes"] == 0
    assert 1 <= result["decisions"] <= 3 and result["decisions_per_s"] > 0
    assert result["panorama_to_goal_ms"]["n"] == result["decisions"]
    assert 0 < result["panorama_to_goal_ms"]["median"] <= result["panorama_to_goal_ms"]["max"]
    # Lock-step and reliable: every panorama the simulator sent reached the navigator.
    assert result["panoramas_sent"] >= result["decisions"]
    assert result["panoramas_delivered"] == result["panoramas_sent"]
    printed = capsys.readouterr().out
    assert "decisions/s" in printed and "panorama -> goal latency" in printed
    assert "delivered/sent" in printed


def test_dagger_bench_reports_episodes_per_hour(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "dagger.json"
    code = bench.main(["dagger", "--episodes", "1", "--checkpoint", str(tiny_checkpoint),
                       "--dataset", str(tiny_dataset), "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())
    assert result["episodes"] == 1 and result["failures"] == 0 and result["alpha"] == 0.1
    assert result["episodes_per_hour"] > 0 and result["episodes_per_hour_wall"] > 0
    assert result["graphs"][0]["bag_mb_per_episode"] > 0
    assert "episodes/h" in capsys.readouterr().out


def test_the_decision_trace_parses():
    text = "\n".join([
        "[DEBUG] [1.0] [navigator]: panorama_trace stamp=10.000000001 received=1",
        "[DEBUG] [1.1] [navigator]: decision_trace n=1 stamp=10.000000001 age_ms=12.5 "
        "latency_ms=80.0 received=1",
        "[DEBUG] [1.2] [navigator]: panorama_trace stamp=10.500000000 received=2",
        "[INFO] [1.3] [navigator]: totals: 2 panoramas received, 1 decisions",
    ])
    log = bench.parse_navigator_log(text)
    assert log["received"] == 2 and log["totals_logged"]
    assert log["received_stamps"] == [10_000_000_001, 10_500_000_000]
    (decision,) = log["decisions"]
    assert decision["stamp_ns"] == 10_000_000_001 and decision["latency_ms"] == 80.0
    assert decision["start_ns"] == 10_000_000_001 + 12_500_000


def _env_after_sourcing(extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")}
    env.update(extra)
    script = (f". {ROOT / 'env.sh'} >/dev/null 2>&1; echo \"$FASTRTPS_DEFAULT_PROFILES_FILE\"; "
              "echo \"$FASTDDS_DEFAULT_PROFILES_FILE\"")
    lines = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                           timeout=60).stdout.splitlines()
    return lines[-2:]


def test_env_sh_applies_the_large_message_profile_unless_one_is_set():
    assert _env_after_sourcing({}) == [str(PROFILE), str(PROFILE)]
    assert _env_after_sourcing({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == ["/mine.xml", ""]
    assert _env_after_sourcing({"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == ["", "/mine.xml"]


def test_the_profile_sizes_shared_memory_and_socket_buffers_for_panoramas():
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PROFILE).getroot()
    transports = {t.findtext("p:type", namespaces=ns): t
                  for t in root.iterfind("p:transport_descriptors/p:transport_descriptor", ns)}
    panorama_128 = 12 * 128 * 128 * (3 + 4)
    assert int(transports["SHM"].findtext("p:segment_size", namespaces=ns)) >= 4 * panorama_128
    for name in ("sendBufferSize", "receiveBufferSize"):
        assert int(transports["UDPv4"].findtext(f"p:{name}", namespaces=ns)) >= 2 * panorama_128
    participant = root.find("p:participant", ns)
    assert participant.get("is_default_profile") == "true"
    used = [e.text for e in participant.iterfind("p:rtps/p:userTransports/p:transport_id", ns)]
    assert sorted(used) == sorted(t.findtext("p:transport_id", namespaces=ns)
                                  for t in transports.values())
    assert bench.profile_path().resolve() == PROFILE.resolve() or bench.profile_path().exists()
