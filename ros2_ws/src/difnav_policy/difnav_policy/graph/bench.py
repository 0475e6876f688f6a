"""Benchmarks of the ROS graph: the closed loop, a panorama flood into the navigator, DAgger
collection. Every node runs as its own process (graph.stack), as in `evaluate` and `dagger`.

    python -m difnav_policy.graph.bench loop   [--width 64|128] [--episodes N] [--sensor-qos]
    python -m difnav_policy.graph.bench flood  [--seconds 60] [--rate 30] [--width 128] [--sensor-qos] [--probe]
    python -m difnav_policy.graph.bench dagger [--domains 1|2] [--episodes N]

loop    simulator + navigator (bundled checkpoint by default) over N episodes: decisions/s,
        panorama -> goal latency (the simulator's stamp of the observation to the stamp of the
        decision, median and p95), panoramas delivered to the navigator / sent by the simulator,
        episodes that stalled (a lost panorama stalls the lock-step loop).
flood   a publisher process sends real-size panoramas + odometry at --rate for --seconds into an
        active navigator (idle_after_stop false): panoramas sent / received, decisions, the age
        of the panorama each decision used, how many newer panoramas had arrived by then,
        decisions after the stream ended (a backlog drains there) and the navigator's RSS at the
        start and end. --probe adds a counting subscriber process with the navigator's QoS:
        transport delivery without the navigator's thinning (it keeps only the newest).
dagger  `dagger collect` with alpha 0.1 and the bundled checkpoint: episodes/hour, with --domains
        2 two graphs side by side in separate ROS domains (ROS_DOMAIN_ID and the next one).

Common: --middleware env|large|default (env: as the environment says, after env.sh the project's
Fast DDS profile; large: that profile; default: Fast DDS's own transports, for a before/after),
--nice N (autogroup nice of every started process, for a shared machine), --json PATH.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from difnav_policy.graph.stack import Stack, rss_mb, wait_for

PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
TRACE = re.compile(r"decision_trace n=(\d+) stamp=(\d+)\.(\d+) age_ms=(\S+) latency_ms=(\S+) "
                   r"received=(\d+)")
RECEIVED = re.compile(r"panorama_trace stamp=(\d+)\.(\d+) received=(\d+)")
TOTALS = re.compile(r"totals: (\d+) panoramas received, (\d+) decisions")
DEBUG_NAVIGATOR = ["--ros-args", "--log-level", "navigator:=debug", "--"]
DAGGER_TARGET_PER_HOUR = 800.0


# --------------------------------------------------------------------------------- helpers
class Stalled(RuntimeError):
    """The closed loop stopped moving (no observation, no decision)."""


def navigator_qos(sensor: bool) -> dict:
    """The navigator's reader QoS of a run: --sensor-qos best effort + volatile (its default),
    else reliable + transient local (the reliable rows of the tables, as before the default
    changed)."""
    if sensor:
        return {"sensor_reliability": "best_effort", "sensor_durability": "volatile"}
    return {"sensor_reliability": "reliable", "sensor_durability": "transient_local"}


def profile_path() -> Path:
    from difnav_policy.resources import package_share_file

    return package_share_file("config/fastdds_large_messages.xml", "difnav_common")


def apply_middleware(choice: str) -> str:
    """Sets this process's (and so its children's) Fast DDS profile variables; returns what is in
    effect. Must run before rclpy.init."""
    if choice == "large":
        path = profile_path()
        if not path.exists():
            raise FileNotFoundError(f"no Fast DDS profile at {path}")
        for name in PROFILE_VARIABLES:
            os.environ[name] = str(path)
    elif choice == "default":
        for name in PROFILE_VARIABLES:
            os.environ.pop(name, None)
    elif choice != "env":
        raise ValueError(f"unknown middleware setting {choice!r}")
    return os.environ.get(PROFILE_VARIABLES[0]) or os.environ.get(PROFILE_VARIABLES[1]) or \
        "Fast DDS defaults (no profile file)"


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if len(values) else math.nan


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def parse_navigator_log(text: str) -> dict:
    """The navigator's decision_trace lines (debug level) and its totals line."""
    decisions = []
    for m in TRACE.finditer(text):
        stamp = int(m.group(2)) * 1_000_000_000 + int(m.group(3))
        age_ms, latency_ms = float(m.group(4)), float(m.group(5))
        decisions.append({"n": int(m.group(1)), "stamp_ns": stamp, "age_ms": age_ms,
                          "latency_ms": latency_ms, "received": int(m.group(6)),
                          "start_ns": stamp + int(age_ms * 1e6)})
    received_stamps = [int(m.group(1)) * 1_000_000_000 + int(m.group(2))
                       for m in RECEIVED.finditer(text)]
    totals = TOTALS.findall(text)
    received = int(totals[-1][0]) if totals else len(received_stamps)
    return {"decisions": decisions, "received": received, "received_stamps": received_stamps,
            "totals_logged": bool(totals)}


def summary(values) -> dict:
    return {"median": percentile(values, 50), "p95": percentile(values, 95),
            "max": float(max(values)) if len(values) else math.nan, "n": len(values)}


def write_json(path: Path | None, result: dict) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(result, indent=2, default=float))


def default_dataset(dataset: Path | None) -> Path:
    if dataset is not None:
        return Path(dataset)
    from difnav_sim.tasks.dataset import ensure_default_dataset

    return Path(ensure_default_dataset())


def default_checkpoint(checkpoint: Path | None) -> Path:
    from difnav_policy.resources import default_checkpoint_path

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint_path()
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return path


def work_dir(out: Path | None, name: str) -> tuple[Path, bool]:
    """(directory, temporary): --out, else a fresh temporary directory removed at the end."""
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        return Path(out), False
    return Path(tempfile.mkdtemp(prefix=f"difnav_bench_{name}_")), True


# ------------------------------------------------------------------------------------ loop
def bench_loop(args) -> dict:
    """Simulator + navigator over N episodes, lock-step, as `evaluate` runs them."""
    from difnav_msgs.msg import StopDecision
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    from difnav_policy.episodes import select_episodes
    from difnav_policy.graph.params import checkpoint_observation, simulator_params
    from difnav_policy.graph.runner import EpisodeRunner
    from difnav_common.qos import COMMAND_QOS

    middleware = apply_middleware(args.middleware)
    checkpoint = default_checkpoint(args.checkpoint)
    dataset = default_dataset(args.dataset)
    observation = {**checkpoint_observation(checkpoint), "width": args.width, "height": args.width}
    _, episodes = select_episodes(dataset, args.split, None, args.episodes)
    out, temporary = work_dir(args.out, "loop")
    odom_stamps, stop_stamps, runs, stalls = [], [], [], []
    progress = [time.monotonic()]  # when the loop last moved (an observation or a decision)

    def on_odom(msg):
        odom_stamps.append(stamp_ns(msg.header.stamp))
        progress[0] = time.monotonic()

    def on_stop(msg):
        stop_stamps.append(stamp_ns(msg.header.stamp))
        progress[0] = time.monotonic()

    try:
        with Stack(out / "logs", autogroup_nice=args.nice) as stack:
            stack.start("simulator", "difnav_sim", "simulator",
                        params=simulator_params(dataset, args.split, observation, args.seed,
                                                args.max_steps))
            navigator = stack.start("navigator", "difnav_policy", "navigator",
                                    extra_args=DEBUG_NAVIGATOR,
                                    params={"checkpoint": str(checkpoint), "seed": args.seed,
                                            **navigator_qos(args.sensor_qos)})

            def liveness():
                stack.check()
                if time.monotonic() - progress[0] > args.stall_timeout:
                    raise Stalled(f"no observation or decision for {args.stall_timeout:.0f} s")

            def run(episode, warmup=False):
                progress[0] = time.monotonic()
                first = len(stop_stamps)
                try:
                    result = runner.run(episode.episode_id, args.split, timeout=args.episode_timeout,
                                        liveness=liveness)
                except (Stalled, TimeoutError) as error:
                    print(f"{'warm-up ' if warmup else ''}episode {episode.episode_id}: {error}",
                          file=sys.stderr)
                    if not warmup:
                        stalls.append({"episode_id": episode.episode_id, "error": str(error)})
                    return
                if not warmup:
                    runs.append({"episode_id": result.episode_id, "wall_s": result.wall_time_s,
                                 "decisions": len(stop_stamps) - first,
                                 "steps": result.result["steps"],
                                 "end_reason": result.result["end_reason"]})

            runner = EpisodeRunner(f"difnav_bench_loop_{os.getpid()}")
            try:
                # Deeper than the navigator's reader: this one counts every observation sent.
                runner.node.create_subscription(Odometry, "odom", on_odom, QoSProfile(
                    depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
                runner.node.create_subscription(StopDecision, "stop", on_stop, COMMAND_QOS)
                runner.wait_ready(timeout=180.0, liveness=stack.check)
                # Warm-up (the navigator's first decision compiles), not measured.
                for episode in episodes[:args.warmup_episodes]:
                    run(episode, warmup=True)
                runner.spin_until(lambda: False, 0.5)
                measured_from = time.time_ns()
                odom_stamps.clear()
                stop_stamps.clear()
                for episode in episodes:
                    run(episode)
                # The last messages in flight.
                runner.spin_until(lambda: False, 0.5)
            finally:
                runner.close()
            navigator.stop(timeout=60.0)  # its totals line
            log = parse_navigator_log(navigator.log_path.read_text(errors="replace"))
    finally:
        if temporary:
            shutil.rmtree(out, ignore_errors=True)
    measured = [d for d in log["decisions"] if d["stamp_ns"] >= measured_from]
    delivered = sum(1 for stamp in log["received_stamps"] if stamp >= measured_from)
    odoms = np.sort(np.asarray(odom_stamps, dtype=np.int64))
    latencies = []
    for stamp in stop_stamps:
        index = np.searchsorted(odoms, stamp, side="right") - 1
        if index >= 0:
            latencies.append((stamp - odoms[index]) / 1e6)
    episode_time = sum(r["wall_s"] for r in runs)
    decision_ms = [d["latency_ms"] for d in measured]
    # What the graph adds to the navigator's own compute (the panorama's transport and its
    # conversion to arrays): a measure that holds up on a machine whose load varies.
    overhead = ([lat - ms for lat, ms in zip(latencies, decision_ms)]
                if len(latencies) == len(decision_ms) else [])
    result = {
        "command": "loop", "width": args.width, "sensor_qos": bool(args.sensor_qos),
        "middleware": middleware, "checkpoint": str(checkpoint), "episodes": len(runs),
        "stalled_episodes": len(stalls), "decisions": len(stop_stamps),
        "episode_time_s": episode_time,
        # Over the finished episodes (a stalled one has no end).
        "decisions_per_s": sum(r["decisions"] for r in runs) / episode_time if episode_time else 0.0,
        "panorama_to_goal_ms": summary(latencies), "decision_compute_ms": summary(decision_ms),
        "graph_overhead_ms": summary(overhead),
        # Distinct stamps: the simulator re-publishes a waiting observation (republish_period).
        "panoramas_sent": len(set(odom_stamps)), "panoramas_delivered": delivered,
        "warmup_episodes": args.warmup_episodes,
        "runs": runs, "stalls": stalls,
    }
    return result


def print_loop(r: dict) -> None:
    lat = r["panorama_to_goal_ms"]
    print(f"loop: {r['width']} px, {'sensor (best effort)' if r['sensor_qos'] else 'reliable'} "
          f"QoS, middleware: {r['middleware']}")
    print(f"  episodes {r['episodes']} finished, {r['stalled_episodes']} stalled; "
          f"{r['decisions']} decisions; {r['decisions_per_s']:.2f} decisions/s over the "
          f"finished episodes ({r['episode_time_s']:.1f} s)")
    print(f"  panorama -> goal latency: median {lat['median']:.0f} ms, p95 {lat['p95']:.0f} ms, "
          f"max {lat['max']:.0f} ms; of which the navigator's compute median "
          f"{r['decision_compute_ms']['median']:.0f} ms, the rest (transport, message conversion) median "
          f"{r['graph_overhead_ms']['median']:.0f} ms, p95 {r['graph_overhead_ms']['p95']:.0f} ms")
    sent = r["panoramas_sent"]
    print(f"  panoramas delivered/sent: {r['panoramas_delivered']}/{sent}"
          + (f" ({100.0 * r['panoramas_delivered'] / sent:.1f} %)" if sent else ""))


# ----------------------------------------------------------------------------------- flood
def make_panoramas(views: int, height: int, width: int, count: int = 4, seed: int = 0):
    """count distinct real-size panoramas (rgb8 + 32FC1 views) with their odometry messages."""
    from difnav_msgs.msg import Panorama
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from difnav_sim.nodes import messages

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        frame = SimpleNamespace(
            rgb=rng.integers(0, 256, (views, height, width, 3), dtype=np.uint8),
            depth=rng.uniform(0.3, 8.0, (views, height, width)).astype(np.float32),
            headings=np.arange(views) * 2 * np.pi / views, hfov=math.pi / 2, max_depth=10.0)
        panorama = messages.panorama(Panorama, Image, frame, Header(frame_id="base_link"))
        odom = Odometry(child_frame_id="base_link")
        odom.header.frame_id = "odom"
        odom.pose.pose.orientation.w = 1.0
        out.append((panorama, odom))
    return out


def run_publisher(args) -> int:
    """The flood's publisher process: after --readers panorama readers matched, warm-up
    panoramas (one every 2 s) until the navigator's first /stop (its first decision compiles),
    then panoramas + odometry (one stamp) at --rate for --seconds; writes every sent stamp of
    that window to --out (JSON)."""
    import rclpy
    from difnav_msgs.msg import Panorama, StopDecision
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data

    from difnav_common.qos import COMMAND_QOS, ODOM_QOS, PANORAMA_QOS

    rclpy.init()
    node = Node("difnav_flood_publisher")
    sensor = bool(args.sensor_qos)
    panorama_pub = node.create_publisher(Panorama, "panorama",
                                         qos_profile_sensor_data if sensor else PANORAMA_QOS)
    odom_pub = node.create_publisher(Odometry, "odom", qos_profile_sensor_data if sensor else ODOM_QOS)
    decided = []
    node.create_subscription(StopDecision, "stop", decided.append, COMMAND_QOS)
    messages = make_panoramas(args.views, args.height, args.width)
    k = 0

    def publish():
        nonlocal k
        panorama, odom = messages[k % len(messages)]
        now = node.get_clock().now()
        odom.header.stamp = panorama.header.stamp = now.to_msg()
        odom.pose.pose.position.x = 0.01 * k
        odom_pub.publish(odom)
        panorama_pub.publish(panorama)
        k += 1
        return now.nanoseconds

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))

    try:
        if not wait_for(lambda: panorama_pub.get_subscription_count() >= args.readers, 120.0):
            print(f"publisher: only {panorama_pub.get_subscription_count()} of {args.readers} "
                  "panorama readers matched", file=sys.stderr)
            return 1
        spin_for(0.5)  # the readers' other subscriptions (odometry) match too
        warm_until = time.monotonic() + args.warmup
        while not decided and time.monotonic() < warm_until:
            publish()
            spin_for(2.0)
        # Without a decision (nothing arrives, e.g. best effort over UDP fragments) the stream
        # runs anyway: its delivery is what is measured then.
        print(f"publisher: {'warmed up' if decided else 'NO decision during the warm-up'} with "
              f"{k} panorama(s); streaming", flush=True)
        spin_for(1.0)
        period = 1.0 / args.rate
        stamps = []
        began = time.monotonic()
        next_time = began
        while time.monotonic() - began < args.seconds:
            stamps.append(publish())
            next_time += period
            delay = next_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                next_time = time.monotonic()  # behind: no burst to catch up
        sent_s = time.monotonic() - began
        spin_for(1.0)  # reliable repairs of the last samples
        Path(args.out).write_text(json.dumps({"sent": len(stamps), "stamps": stamps,
                                              "seconds": sent_s, "warmup_sent": k - len(stamps),
                                              "warmed_up": bool(decided)}))
        print(f"publisher: {len(stamps)} panoramas in {sent_s:.1f} s", flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_counter(args) -> int:
    """The flood's probe: counts panoramas with the navigator's QoS until SIGTERM or --seconds;
    writes the received stamps to --out (JSON) after each second and at the end."""
    import rclpy
    from difnav_msgs.msg import Panorama
    from rclpy.node import Node

    from difnav_common.qos import PANORAMA_QOS, PANORAMA_SENSOR_QOS
    from difnav_common.signals import StopSignals

    rclpy.init()
    signals = StopSignals()
    node = Node("difnav_flood_probe")
    stamps = []
    node.create_subscription(Panorama, "panorama",
                             lambda m: stamps.append(stamp_ns(m.header.stamp)),
                             PANORAMA_SENSOR_QOS if args.sensor_qos else PANORAMA_QOS)

    def save():
        Path(args.out).write_text(json.dumps({"received": len(stamps), "stamps": stamps}))

    node.create_timer(1.0, save)
    try:
        signals.spin(node)
    finally:
        save()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def bench_flood(args) -> dict:
    import rclpy
    from difnav_msgs.msg import StopDecision
    from rclpy.node import Node
    from std_msgs.msg import String

    from difnav_common.qos import COMMAND_QOS

    middleware = apply_middleware(args.middleware)
    checkpoint = default_checkpoint(args.checkpoint)
    out, temporary = work_dir(args.out, "flood")
    stops, rss = [], []
    sent_file, probe_file = out / "sent.json", out / "probe.json"
    try:
        with Stack(out / "logs", autogroup_nice=args.nice) as stack:
            navigator = stack.start("navigator", "difnav_policy", "navigator",
                                    extra_args=DEBUG_NAVIGATOR,
                                    params={"checkpoint": str(checkpoint), "seed": args.seed,
                                            **navigator_qos(args.sensor_qos),
                                            "idle_after_stop": False})
            common = ["--width", str(args.width), "--height", str(args.width)]
            if args.sensor_qos:
                common.append("--sensor-qos")
            if args.probe:
                stack.start_command("probe", [sys.executable, "-m", "difnav_policy.graph.bench",
                                              "count", "--out", str(probe_file), *common])
            if not rclpy.ok():
                rclpy.init()
            node = Node(f"difnav_bench_flood_{os.getpid()}")
            try:
                node.create_subscription(StopDecision, "stop",
                                         lambda m: stops.append(time.time_ns()), COMMAND_QOS)
                instruction = node.create_publisher(String, "instruction", COMMAND_QOS)

                def check_navigator():
                    if not navigator.alive():
                        raise RuntimeError(f"the navigator exited (code "
                                           f"{navigator.process.returncode}):\n{navigator.tail()}")

                def spin_until(predicate, timeout):
                    deadline = time.monotonic() + timeout
                    while time.monotonic() < deadline:
                        if predicate():
                            return True
                        check_navigator()
                        rclpy.spin_once(node, timeout_sec=0.05)
                    return predicate()

                ready = spin_until(lambda: instruction.get_subscription_count() > 0
                                   and node.count_publishers("candidate_waypoints") > 0, 180.0)
                if not ready:
                    raise TimeoutError("navigator not up after 180 s:\n" + navigator.tail())
                instruction.publish(String(data="walk down the hallway and stop at the door"))
                if not spin_until(lambda: "new instruction" in navigator.log_path.read_text(
                        errors="replace"), 60.0):
                    raise TimeoutError("the navigator did not take the instruction:\n" +
                                       navigator.tail())
                publisher = stack.start_command(
                    "publisher", [sys.executable, "-m", "difnav_policy.graph.bench", "publish",
                                  "--rate", str(args.rate), "--seconds", str(args.seconds),
                                  "--readers", str(2 if args.probe else 1),
                                  "--out", str(sent_file), *common])
                pid = navigator.process.pid
                next_sample = 0.0
                deadline = time.monotonic() + args.seconds + 600.0
                while publisher.process.poll() is None:
                    if time.monotonic() > deadline:
                        raise TimeoutError("the publisher did not finish:\n" + publisher.tail())
                    check_navigator()
                    if time.monotonic() >= next_sample:
                        rss.append((time.time_ns(), rss_mb(pid)))
                        next_sample = time.monotonic() + 1.0
                    rclpy.spin_once(node, timeout_sec=0.05)
                if publisher.process.returncode != 0:
                    raise RuntimeError("publisher failed:\n" + publisher.tail())
                # Decisions still coming after the stream ended are a backlog draining.
                spin_until(lambda: False, args.drain)
                rss.append((time.time_ns(), rss_mb(pid)))
            finally:
                node.destroy_node()
                rclpy.try_shutdown()
            navigator.stop(timeout=60.0)  # its totals line
            if "probe" in stack.processes:
                stack.processes["probe"].stop()
            log = parse_navigator_log(navigator.log_path.read_text(errors="replace"))
            sent = json.loads(sent_file.read_text())
            probe = json.loads(probe_file.read_text()) if probe_file.exists() else None
    finally:
        if temporary:
            shutil.rmtree(out, ignore_errors=True)
    return flood_result(args, middleware, sent, log, stops, rss, probe)


def flood_result(args, middleware: str, sent: dict, log: dict, stops, rss, probe) -> dict:
    sent_stamps = np.asarray(sent["stamps"], dtype=np.int64)
    first, last = int(sent_stamps[0]), int(sent_stamps[-1])
    window = [d for d in log["decisions"] if first <= d["stamp_ns"] <= last]
    used = np.asarray([d["stamp_ns"] for d in window], dtype=np.int64)
    # Newer panoramas already sent when a decision began (10 ms allowed for the transfer).
    newer = [max(0, int(np.searchsorted(sent_stamps, d["start_ns"] - 10_000_000, side="right")
                        - np.searchsorted(sent_stamps, d["stamp_ns"], side="right")))
             for d in window]
    # Panoramas that were sent after the one a decision used and before the previous decision
    # ended (50 ms allowed for the transfer): they were there to be taken, so a positive count
    # means that the decision worked through a queue instead of the newest panorama.
    queued = []
    for previous, decision in zip(window, window[1:]):
        end = previous["start_ns"] + int(previous["latency_ms"] * 1e6) - 50_000_000
        queued.append(max(0, int(np.searchsorted(sent_stamps, end, side="right")
                                 - np.searchsorted(sent_stamps, decision["stamp_ns"], side="right"))))
    after_end = [d for d in log["decisions"] if d["start_ns"] > last + 10_000_000]
    memory = [(t, m) for t, m in rss if math.isfinite(m)]
    # RSS once warmed up: the first sample 20 % into the stream (at most 10 s in).
    warm_ns = first + int(min(10.0, 0.2 * args.seconds) * 1e9)
    warm = next((m for t, m in memory if t >= warm_ns), math.nan)
    result = {
        "command": "flood", "width": args.width, "rate_hz": args.rate, "seconds": args.seconds,
        "sensor_qos": bool(args.sensor_qos), "middleware": middleware,
        "warmed_up": bool(sent.get("warmed_up", True)),
        "panoramas_sent": int(sent["sent"]), "sent_rate_hz": sent["sent"] / max(sent["seconds"], 1e-9),
        "panoramas_received": int(np.isin(np.asarray(log["received_stamps"], dtype=np.int64),
                                          sent_stamps).sum()),
        "decisions": len(window),
        "stops_received": len(stops), "decisions_per_s": len(window) / max(sent["seconds"], 1e-9),
        "repeated_panoramas": int(len(used) - len(np.unique(used))),
        "panorama_age_at_start_ms": summary([d["age_ms"] for d in window]),
        "panorama_age_at_decision_ms": summary([d["age_ms"] + d["latency_ms"] for d in window]),
        "decision_compute_ms": summary([d["latency_ms"] for d in window]),
        "newer_panoramas_at_start": summary(newer),
        "queued_behind": summary(queued),
        "decisions_after_stream_end": len(after_end),
        "navigator_rss_mb": {"start": memory[0][1] if memory else math.nan, "warm": warm,
                             "end": memory[-1][1] if memory else math.nan,
                             "max": max(m for _, m in memory) if memory else math.nan,
                             "samples": len(memory)},
    }
    if probe is not None:
        got = np.asarray(probe["stamps"], dtype=np.int64)
        result["probe_received"] = int(np.isin(got, sent_stamps).sum())
    return result


def print_flood(r: dict) -> None:
    age, done = r["panorama_age_at_start_ms"], r["panorama_age_at_decision_ms"]
    newer, mem = r["newer_panoramas_at_start"], r["navigator_rss_mb"]
    print(f"flood: {r['panoramas_sent']} panoramas of 12 x {r['width']} px at "
          f"{r['sent_rate_hz']:.1f} Hz for {r['seconds']:.0f} s, "
          f"{'sensor (best effort)' if r['sensor_qos'] else 'reliable'} QoS, middleware: "
          f"{r['middleware']}")
    print(f"  navigator received {r['panoramas_received']}/{r['panoramas_sent']}"
          + (f", probe received {r['probe_received']}/{r['panoramas_sent']}"
             if "probe_received" in r else ""))
    print(f"  decisions {r['decisions']} ({r['decisions_per_s']:.2f}/s), each on a distinct panorama: "
          f"{'yes' if r['repeated_panoramas'] == 0 else 'no'}; decisions after the stream ended: "
          f"{r['decisions_after_stream_end']}")
    print(f"  age of the panorama used: at decision start median {age['median']:.0f} ms, p95 "
          f"{age['p95']:.0f} ms, max {age['max']:.0f} ms; at the decision median "
          f"{done['median']:.0f} ms, p95 {done['p95']:.0f} ms")
    queued = r["queued_behind"]
    print(f"  newer panoramas already sent at decision start: median {newer['median']:.0f}, "
          f"p95 {newer['p95']:.0f}, max {newer['max']:.0f}; sent before the previous decision "
          f"ended yet newer than the one used (a queue): median {queued['median']:.0f}, "
          f"max {queued['max']:.0f}")
    print(f"  navigator RSS: {mem['start']:.0f} MB at stream start, {mem['warm']:.0f} MB warmed up, "
          f"{mem['end']:.0f} MB at end, max {mem['max']:.0f} MB ({mem['samples']} samples)")


# ---------------------------------------------------------------------------------- dagger
COLLECTED = re.compile(r"(\d+) episodes recorded in .* \((\d+) failed\), (\d+) episodes/h, "
                       r"([\d.]+) MB per bag")


def bench_dagger(args) -> dict:
    """`dagger collect` (its own CLI, in a process per graph; a graph in ROS domain
    ROS_DOMAIN_ID + i): the episodes/hour it reports, over all graphs."""
    middleware = apply_middleware(args.middleware)
    checkpoint = default_checkpoint(args.checkpoint)
    base = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    per_graph = max(1, math.ceil(args.episodes / args.domains))
    out, temporary = work_dir(args.out, "dagger")
    graphs = []
    try:
        with Stack(out / "logs", autogroup_nice=args.nice) as stack:
            for i in range(args.domains):
                command = [sys.executable, "-m", "difnav_policy.experiments.dagger_protocol",
                           "collect", "--out", str(out / f"graph_{i}" / "bags"),
                           "--alpha", str(args.alpha), "--checkpoint", str(checkpoint),
                           "--episodes", str(per_graph), "--split", args.split,
                           "--seed", str(args.seed + i)]
                if args.dataset is not None:
                    command += ["--dataset", str(args.dataset)]
                env = {"ROS_DOMAIN_ID": str(base + i)}
                if args.nice is not None:
                    env["DIFNAV_AUTOGROUP_NICE"] = str(args.nice)  # the graph's own processes
                stack.start_command(f"collect_{i}", command, env=env)
            began = time.monotonic()
            while any(p.alive() for p in stack.processes.values()):
                time.sleep(0.5)
            wall = time.monotonic() - began
            for i, process in enumerate(stack.processes.values()):
                found = COLLECTED.findall(process.log_path.read_text(errors="replace"))
                if process.process.returncode != 0 or not found:
                    raise RuntimeError(f"dagger collect {i} failed (code "
                                       f"{process.process.returncode}):\n{process.tail()}")
                episodes, failures, rate, mb = found[-1]
                graphs.append({"domain_id": base + i, "episodes": int(episodes),
                               "failures": int(failures), "episodes_per_hour": float(rate),
                               "bag_mb_per_episode": float(mb)})
    finally:
        if temporary:
            shutil.rmtree(out, ignore_errors=True)
    episodes = sum(g["episodes"] for g in graphs)
    # Each graph's own rate counts from its stack's start (checkpoint loading included); the
    # graphs run side by side, so theirs add up. The command's wall time includes every start-up.
    return {"command": "dagger", "domains": args.domains, "alpha": args.alpha,
            "middleware": middleware, "checkpoint": str(checkpoint), "episodes": episodes,
            "failures": sum(g["failures"] for g in graphs), "wall_s": wall,
            "episodes_per_hour": sum(g["episodes_per_hour"] for g in graphs),
            "episodes_per_hour_wall": 3600.0 * episodes / wall if wall else 0.0,
            "bag_mb_per_episode": sum(g["bag_mb_per_episode"] * g["episodes"] for g in graphs)
            / max(episodes, 1),
            "target_per_hour": DAGGER_TARGET_PER_HOUR, "graphs": graphs}


def print_dagger(r: dict) -> None:
    met = r["episodes_per_hour"] >= r["target_per_hour"]
    print(f"dagger collect: alpha {r['alpha']:g}, {r['domains']} graph(s), each in its own ROS "
          f"domain, middleware: {r['middleware']}")
    print(f"  {r['episodes']} episodes ({r['failures']} failed): {r['episodes_per_hour']:.0f} "
          f"episodes/h as `dagger collect` counts (from its stack's start), "
          f"{r['episodes_per_hour_wall']:.0f}/h over the command's {r['wall_s']:.0f} s with "
          f"Python start-up; {r['bag_mb_per_episode']:.2f} MB per episode bag")
    print(f"  target >= {r['target_per_hour']:.0f} episodes/h: {'met' if met else 'NOT met'}")


# ------------------------------------------------------------------------------------- CLI
def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.graph.bench",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("--checkpoint", type=Path, default=None,
                       help="policy (default: the bundled checkpoint)")
        p.add_argument("--middleware", choices=("env", "large", "default"), default="env",
                       help="Fast DDS profile: as the environment says (env.sh: the project's), "
                            "the project's (large), or Fast DDS's defaults (default)")
        p.add_argument("--nice", type=int, default=None,
                       help="autogroup nice value of every started process (shared machine)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--json", type=Path, default=None, help="also write the result here")
        p.add_argument("--out", type=Path, default=None,
                       help="keep logs (and bags) here (default: a temporary directory)")

    p = sub.add_parser("loop", help="closed loop: decisions/s, panorama -> goal latency")
    common(p)
    p.add_argument("--width", type=int, default=64, help="view width and height [px]")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--sensor-qos", action="store_true",
                   help="the navigator reads panoramas and odometry best effort (sensor_qos:=true)")
    p.add_argument("--dataset", type=Path, default=None)
    p.add_argument("--split", default="val_seen")
    p.add_argument("--stall-timeout", type=float, default=120.0,
                   help="seconds without an observation or a decision before an episode counts "
                        "as stalled (a lost panorama stalls the lock-step loop)")
    p.add_argument("--episode-timeout", type=float, default=1800.0,
                   help="seconds an episode may last at most")
    p.add_argument("--max-steps", type=int, default=0,
                   help="decisions per episode before it ends (0: the simulator's, 75)")
    p.add_argument("--warmup-episodes", type=int, default=1,
                   help="episodes run first and not measured (the first decision compiles)")

    p = sub.add_parser("flood", help="panoramas at --rate into the navigator: newest-first, memory")
    common(p)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--rate", type=float, default=30.0, help="panoramas per second")
    p.add_argument("--width", type=int, default=128, help="view width and height [px]")
    p.add_argument("--sensor-qos", action="store_true",
                   help="best-effort publisher (sensor data QoS) and navigator sensor_qos:=true")
    p.add_argument("--probe", action="store_true",
                   help="also count the panoramas in a subscriber process that only counts")
    p.add_argument("--drain", type=float, default=3.0,
                   help="seconds to watch for decisions after the stream ended")

    p = sub.add_parser("dagger", help="DAgger collection episodes/hour")
    common(p)
    p.add_argument("--domains", type=int, default=1, choices=(1, 2, 3, 4),
                   help="graphs side by side, each in its own ROS domain")
    p.add_argument("--episodes", type=int, default=20,
                   help="episodes in all, split evenly over the graphs (each takes the split's "
                        "first ones, with its own seed)")
    p.add_argument("--alpha", type=float, default=0.1)
    p.add_argument("--dataset", type=Path, default=None)
    p.add_argument("--split", default="train")

    for name, fn in (("publish", "flood's publisher process"), ("count", "flood's probe")):
        p = sub.add_parser(name, help=f"(internal) the {fn}")
        p.add_argument("--out", type=Path, required=True)
        p.add_argument("--rate", type=float, default=30.0)
        p.add_argument("--seconds", type=float, default=60.0)
        p.add_argument("--width", type=int, default=128)
        p.add_argument("--height", type=int, default=128)
        p.add_argument("--views", type=int, default=12)
        p.add_argument("--readers", type=int, default=1)
        p.add_argument("--warmup", type=float, default=180.0)
        p.add_argument("--sensor-qos", action="store_true")
    args = parser.parse_args(argv)
    if args.command in ("loop", "flood") and args.width < 1:
        parser.error("--width must be positive")
    return args


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.command == "publish":
        return run_publisher(args)
    if args.command == "count":
        return run_counter(args)
    bench, show = {"loop": (bench_loop, print_loop), "flood": (bench_flood, print_flood),
                   "dagger": (bench_dagger, print_dagger)}[args.command]
    try:
        result = bench(args)
    except (FileNotFoundError, TimeoutError, RuntimeError) as error:
        print(f"bench {args.command}: {error}", file=sys.stderr)
        return 1
    show(result)
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
