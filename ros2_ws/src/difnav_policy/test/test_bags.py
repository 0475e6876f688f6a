"""Episode bags: round trips (mcap, sqlite3), rclpy interoperability, mcap-ros2 decoding, partial bags."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from difnav_policy.data.bags import (
    COMPLETE_TOPIC,
    COMPRESSION_KEY,
    DEFAULT_COMPRESSION,
    DEFAULT_ZSTD_LEVEL,
    BagError,
    EpisodeBagWriter,
    default_message,
    get_episode_typestore,
    header,
    list_episode_bags,
    numpy_to_panorama,
    panorama_to_numpy,
    point_msg,
    pose_msg,
    read_episode_bag,
    write_episode_record,
)
from difnav_policy.data.records import DecisionRecord, EpisodeRecord

VIEWS, H, W = 12, 6, 8


def make_decision(rng, step, pose, label_valid=True):
    return DecisionRecord(
        step=step,
        rgb=rng.integers(0, 256, (VIEWS, H, W, 3), dtype=np.uint8),
        depth=rng.uniform(0.1, 10.0, (VIEWS, H, W)).astype(np.float32),
        headings=(np.arange(VIEWS) * 2 * np.pi / VIEWS).astype(np.float32),
        pose=pose, label_valid=label_valid,
        expert_waypoint=np.array([pose[0] + 0.5, pose[1], pose[2]]), expert_stop=step == 2,
        expert_geodesic_distance=4.0 - step, expert_executed=step % 2 == 0,
        executed_waypoint=np.array([pose[0] + 0.5, pose[1] + 0.1, pose[2]]), executed_stop=False,
        policy_waypoint=np.array([pose[0] + 0.4, pose[1] - 0.2, pose[2]]), policy_stop=False,
        policy_predicted_distance=0.25 + step,
    )


def make_record(seed=0, decisions=3):
    rng = np.random.default_rng(seed)
    return EpisodeRecord(
        episode_id=f"ep{seed}", scene_id="scene_a", trajectory_id="7", scene_category="open_area",
        split="train", instruction="walk past the table and stop at the door",
        start_pose=(0.0, 1.0, 0.0, 0.5), goal=np.array([3.0, 1.0, 0.0]), success_radius=3.0,
        geodesic_distance=3.2, reference_path=np.array([[0, 1, 0], [1.5, 1, 0], [3, 1, 0]], float),
        max_steps=75,
        decisions=[make_decision(rng, i, (0.5 * i, 1.0, 0.0, 0.5 - 0.1 * i)) for i in range(decisions)],
        result={"episode_id": f"ep{seed}", "scene_id": "scene_a", "scene_category": "open_area",
                "end_reason": "stop", "success": True, "oracle_success": True,
                "trajectory_length": 1.0, "navigation_error": 1.5, "spl": 0.75, "ndtw": 0.5,
                "sdtw": 0.5, "collisions": 1, "steps": decisions, "rejected_goals": 0,
                "clipped_goals": 2, "trajectory": np.array([[0, 1, 0], [0.5, 1, 0]], float)},
    )


@pytest.mark.parametrize("compression", ["zstd", "none"])
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip(tmp_path, storage, compression):
    record = make_record()
    bag = write_episode_record(tmp_path / "ep", record, storage=storage, compression=compression)
    assert not (tmp_path / "ep.partial").exists()
    back = read_episode_bag(bag)
    assert back.complete
    assert back.unpaired_decisions == 0
    for name in ("episode_id", "scene_id", "trajectory_id", "scene_category", "split", "instruction",
                 "max_steps"):
        assert getattr(back, name) == getattr(record, name)
    np.testing.assert_allclose(back.start_pose, record.start_pose, atol=1e-9)
    np.testing.assert_allclose(back.reference_path, record.reference_path)
    assert len(back.decisions) == len(record.decisions)
    for a, b in zip(back.decisions, record.decisions):
        assert a.step == b.step
        assert a.rgb.dtype == np.uint8 and a.depth.dtype == np.float32
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.headings, b.headings)
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-9)
        for name in ("expert_waypoint", "executed_waypoint", "policy_waypoint"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name))
        for name in ("label_valid", "expert_stop", "expert_executed", "executed_stop", "policy_stop"):
            assert getattr(a, name) == getattr(b, name)
        assert a.expert_geodesic_distance == pytest.approx(b.expert_geodesic_distance)
        assert a.policy_predicted_distance == pytest.approx(b.policy_predicted_distance)
    assert back.result["spl"] == pytest.approx(0.75)
    assert back.result["clipped_goals"] == 2 and back.result["end_reason"] == "stop"
    np.testing.assert_allclose(back.result["trajectory"], record.result["trajectory"])
    without = read_episode_bag(bag, images=False)
    assert without.decisions[0].rgb is None
    np.testing.assert_array_equal(without.decisions[0].headings, record.decisions[0].headings)


def _chunk_compressions(bag):
    """The compression of every chunk of a bag's mcap file, as the mcap library reads it."""
    from mcap.reader import make_reader

    (mcap_file,) = Path(bag).glob("*.mcap")
    with mcap_file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    return {chunk.compression for chunk in summary.chunk_indexes}


def _metadata(bag):
    import yaml

    return yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def make_smooth_record(seed=0, decisions=4, size=32):
    """A record whose images compress like renderings (gradients, flat regions), with NaN and
    +-inf depth pixels."""
    record = make_record(seed, decisions)
    yy, xx = np.mgrid[0:size, 0:size]
    for i, d in enumerate(record.decisions):
        d.rgb = np.stack([np.stack([(xx * 4 + v + i) % 256, (yy * 3) % 256, np.full_like(xx, 40 * v)], -1)
                          for v in range(VIEWS)]).astype(np.uint8)
        depth = np.stack([0.5 + (yy + v) * 0.1237 + 0.001 * i for v in range(VIEWS)]).astype(np.float32)
        depth[0, 0, 0], depth[1, 2, 3], depth[2, 4, 5] = np.nan, np.inf, -np.inf
        d.depth = depth
    return record


def test_new_bags_are_zstd_chunk_compressed_by_default(tmp_path):
    assert DEFAULT_COMPRESSION == "zstd"
    assert EpisodeBagWriter(tmp_path / "x").compression == "zstd"
    record = make_smooth_record()
    bag = write_episode_record(tmp_path / "new", record)
    old = write_episode_record(tmp_path / "old", record, compression="none")
    assert _chunk_compressions(bag) == {"zstd"} and _chunk_compressions(old) == {""}
    meta = _metadata(bag)
    # Storage-side compression: rosbag2's own compression fields stay empty, as rosbag2 writes it.
    assert meta["compression_mode"] == "" and meta["compression_format"] == ""
    assert meta["custom_data"][COMPRESSION_KEY] == f"zstd level {DEFAULT_ZSTD_LEVEL} mcap chunks"
    assert _metadata(old)["custom_data"][COMPRESSION_KEY] == "none"
    size = lambda b: sum(f.stat().st_size for f in b.rglob("*") if f.is_file())  # noqa: E731
    assert size(bag) * 2 < size(old)
    # The node's way: a writer opened with only a path (and storage) compresses too.
    with EpisodeBagWriter(tmp_path / "node", storage="mcap") as writer:
        writer.write("/episode", "difnav_msgs/msg/EpisodeInfo",
                     default_message("difnav_msgs/msg/EpisodeInfo", episode_id="n"), 1)
    assert _chunk_compressions(tmp_path / "node") == {"zstd"}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compressed_bag_round_trips_exactly_with_nan_and_inf(tmp_path, storage):
    record = make_smooth_record()
    back = read_episode_bag(write_episode_record(tmp_path / "ep", record, storage=storage))
    assert back.complete and len(back.decisions) == len(record.decisions)
    for a, b in zip(back.decisions, record.decisions):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        assert a.depth.dtype == np.float32
        np.testing.assert_array_equal(a.depth, b.depth)  # bit-exact, NaN where NaN
        assert np.isnan(a.depth[0, 0, 0]) and a.depth[1, 2, 3] == np.inf and a.depth[2, 4, 5] == -np.inf
    if storage == "sqlite3":
        meta = _metadata(tmp_path / "ep")
        assert meta["compression_mode"] == "message" and meta["compression_format"] == "zstd"


def test_old_uncompressed_bags_still_read(tmp_path):
    """A bag as the writer of before made it (rosbags' Writer, no compression), mcap and sqlite3,
    is read and listed next to new compressed ones."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    store = get_episode_typestore()
    record = make_smooth_record(decisions=2)
    for storage, plugin in (("mcap", StoragePlugin.MCAP), ("sqlite3", StoragePlugin.SQLITE3)):
        path = tmp_path / f"old_{storage}"
        with Writer(path, version=9, storage_plugin=plugin) as writer:
            conns = {}
            info = default_message("difnav_msgs/msg/EpisodeInfo", store, episode_id=f"old_{storage}")
            for topic, msgtype, msg, t in [
                ("/episode", "difnav_msgs/msg/EpisodeInfo", info, 1),
                *[("/panorama", "difnav_msgs/msg/Panorama",
                   numpy_to_panorama(d.rgb, d.depth, d.headings, d.hfov, d.max_depth, 10 + 10 * i),
                   10 + 10 * i) for i, d in enumerate(record.decisions)],
                *[("/dagger/decision", "difnav_msgs/msg/DaggerDecision",
                   default_message("difnav_msgs/msg/DaggerDecision", store, step=i, label_valid=True),
                   15 + 10 * i) for i in range(2)],
                (COMPLETE_TOPIC, "std_msgs/msg/Empty", default_message("std_msgs/msg/Empty", store), 40),
            ]:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(conns[topic], t, store.serialize_cdr(msg, msgtype))
        if storage == "mcap":
            assert _chunk_compressions(path) == {""}
        back = read_episode_bag(path)
        assert back.episode_id == f"old_{storage}" and back.complete and len(back.decisions) == 2
        for a, b in zip(back.decisions, record.decisions):
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.depth, b.depth)
    write_episode_record(tmp_path / "new", record)
    assert list_episode_bags([tmp_path]) == [tmp_path / "new", tmp_path / "old_mcap",
                                             tmp_path / "old_sqlite3"]


def test_compression_level_and_options(tmp_path):
    record = make_smooth_record(size=48)
    fast = write_episode_record(tmp_path / "fast", record, compression_level=1)
    small = write_episode_record(tmp_path / "small", record, compression_level=19)
    size = lambda b: sum(f.stat().st_size for f in b.rglob("*.mcap"))  # noqa: E731
    assert size(small) < size(fast)
    assert _metadata(small)["custom_data"][COMPRESSION_KEY] == "zstd level 19 mcap chunks"
    for bag in (fast, small):
        np.testing.assert_array_equal(read_episode_bag(bag).decisions[3].rgb, record.decisions[3].rgb)
    with pytest.raises(ValueError, match="compression 'lz4'"):
        EpisodeBagWriter(tmp_path / "x", compression="lz4")
    for level in (0, 23, 3.0, True):
        with pytest.raises(ValueError, match="compression_level"):
            EpisodeBagWriter(tmp_path / "x", compression_level=level)
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.partial").exists()


def test_16uc1_depth_is_opt_in_within_half_a_millimetre(tmp_path):
    record = make_smooth_record()
    for d in record.decisions:
        d.depth = np.nan_to_num(d.depth, nan=10.0, posinf=10.0, neginf=0.001)
    bag = write_episode_record(tmp_path / "mm", record, depth_encoding="16UC1")
    back = read_episode_bag(bag)
    for a, b in zip(back.decisions, record.decisions):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        assert a.depth.dtype == np.float32
        assert np.max(np.abs(a.depth.astype(np.float64) - b.depth)) <= 0.0005 + 1e-6
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with next(bag.glob("*.mcap")).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        pano = next(m for _, c, _, m in reader.iter_decoded_messages(topics=["/panorama"]))
    assert pano.depth[0].encoding == "16UC1" and pano.depth[0].step == 2 * 32
    # NaN/inf (or depth beyond 65.535 m) cannot be held: refused before a bag is opened.
    with pytest.raises(ValueError, match="NaN or inf"):
        write_episode_record(tmp_path / "bad", make_smooth_record(), depth_encoding="16UC1")
    far = make_smooth_record()
    for d in far.decisions:
        d.depth = np.full_like(d.depth, 70.0)
    with pytest.raises(ValueError, match="65.535"):
        write_episode_record(tmp_path / "far", far, depth_encoding="16UC1")
    near = make_smooth_record()  # 0 mm would read back as "no return"
    for d in near.decisions:
        d.depth = np.zeros_like(d.depth)
    with pytest.raises(ValueError, match="no return"):
        write_episode_record(tmp_path / "near", near, depth_encoding="16UC1")
    with pytest.raises(ValueError, match="depth_encoding"):
        write_episode_record(tmp_path / "f16", record, depth_encoding="32FC2")
    assert not any(p.name.startswith(("bad", "far", "near", "f16")) for p in tmp_path.iterdir())


def test_decision_pairs_with_latest_panorama_before_it(tmp_path):
    rng = np.random.default_rng(1)
    store = get_episode_typestore()
    panos = [make_decision(rng, i, (0.0, 0.0, 0.0, 0.0)) for i in range(3)]

    def decision(step, t):
        return default_message("difnav_msgs/msg/DaggerDecision", store, header=header(t, "odom"),
                               step=step, label_valid=True, agent_pose=pose_msg((step, 0, 0, 0)))

    with EpisodeBagWriter(tmp_path / "ep") as bag:
        info = default_message("difnav_msgs/msg/EpisodeInfo", store, episode_id="e", instruction="go")
        bag.write("/episode", "difnav_msgs/msg/EpisodeInfo", info, 5)
        bag.write("/dagger/decision", "difnav_msgs/msg/DaggerDecision", decision(9, 6), 6)
        for t, p in zip((10, 30, 40), panos):
            msg = numpy_to_panorama(p.rgb, p.depth, p.headings, p.hfov, p.max_depth, t)
            bag.write("/panorama", "difnav_msgs/msg/Panorama", msg, t)
            if t == 10:
                bag.write("/dagger/decision", "difnav_msgs/msg/DaggerDecision", decision(0, 10), 10)
        bag.write("/dagger/decision", "difnav_msgs/msg/DaggerDecision", decision(1, 50), 50)
    record = read_episode_bag(tmp_path / "ep")
    assert record.unpaired_decisions == 1
    assert [d.step for d in record.decisions] == [0, 1]
    np.testing.assert_array_equal(record.decisions[0].rgb, panos[0].rgb)  # same log time
    np.testing.assert_array_equal(record.decisions[1].rgb, panos[2].rgb)  # latest before it
    assert record.instruction == "go" and record.result is None


def test_panorama_validation():
    p = make_decision(np.random.default_rng(2), 0, (0, 0, 0, 0))
    msg = numpy_to_panorama(p.rgb, p.depth, p.headings, 1.57, 10.0)
    arrays = panorama_to_numpy(msg)
    np.testing.assert_array_equal(arrays.rgb, p.rgb)
    # The bag reader decodes with the nodes' codec (difnav_common.observation): bgr8 is accepted.
    msg.rgb[3].encoding = "bgr8"
    np.testing.assert_array_equal(panorama_to_numpy(msg).rgb[3], p.rgb[3][..., ::-1])
    msg.rgb[3].encoding = "mono8"
    with pytest.raises(ValueError, match="rgb view 3: encoding 'mono8'"):
        panorama_to_numpy(msg)
    msg = numpy_to_panorama(p.rgb, p.depth, p.headings, 1.57, 10.0)
    msg.depth[1].step = W * 3
    with pytest.raises(ValueError, match="depth view 1: step"):
        panorama_to_numpy(msg)
    msg = numpy_to_panorama(p.rgb, p.depth, p.headings, 1.57, 10.0)
    msg.depth = msg.depth[:-1]
    with pytest.raises(ValueError, match="12 headings but 12 rgb and 11 depth"):
        panorama_to_numpy(msg)
    with pytest.raises(ValueError, match="depth shape"):
        numpy_to_panorama(p.rgb, p.depth[:, :-1], p.headings, 1.57, 10.0)
    with pytest.raises(ValueError, match="storage"):
        EpisodeBagWriter("x", storage="rosbag1")


def test_mcap_decodes_with_mcap_ros2_reader(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    record = make_record(decisions=2)
    bag = write_episode_record(tmp_path / "ep", record)  # zstd chunks, the default
    assert _chunk_compressions(bag) == {"zstd"}
    (mcap_file,) = bag.glob("*.mcap")
    seen = {}
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(msg)
    assert len(seen["/panorama"]) == 2 and len(seen["/dagger/decision"]) == 2
    pano = seen["/panorama"][1]
    assert pano.rgb[4].encoding == "rgb8" and pano.depth[4].encoding == "32FC1"
    rgb = np.frombuffer(bytes(pano.rgb[4].data), np.uint8).reshape(H, W, 3)
    np.testing.assert_array_equal(rgb, record.decisions[1].rgb[4])
    depth = np.frombuffer(bytes(pano.depth[4].data), "<f4").reshape(H, W)
    np.testing.assert_array_equal(depth, record.decisions[1].depth[4])
    d = seen["/dagger/decision"][1]
    assert d.step == 1 and d.expert_executed is False
    assert d.expert_waypoint.x == pytest.approx(record.decisions[1].expert_waypoint[0])
    assert seen["/episode"][0].instruction == record.instruction
    assert COMPLETE_TOPIC in seen


def _ros_env():
    """Environment in which a child process imports rclpy and the built difnav_msgs, or None."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(__file__).resolve().parents[3] / "install" / "difnav_msgs")
    prefix = next((p for p in prefixes if (p / "share" / "difnav_msgs").is_dir()), None)
    if prefix is None:
        return None
    pyver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    env = dict(os.environ)
    for var, path in (("PYTHONPATH", prefix / "lib" / pyver / "site-packages"),
                      ("LD_LIBRARY_PATH", prefix / "lib"), ("AMENT_PREFIX_PATH", prefix)):
        env[var] = os.pathsep.join(x for x in (str(path), env.get(var, "")) if x)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([env["AMENT_PREFIX_PATH"], sys.prefix])
    return env


CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    from rclpy.serialization import serialize_message, deserialize_message
    from difnav_msgs.msg import Panorama, DaggerDecision
    from sensor_msgs.msg import Image
    pano = Panorama(hfov=1.5, max_depth=10.0, headings=[0.0, 3.14])
    for v in range(2):
        rgb = np.arange(2 * 3 * 3, dtype=np.uint8) + v
        depth = (np.arange(2 * 3, dtype='<f4') + 0.5 * v).view(np.uint8)
        pano.rgb.append(Image(height=2, width=3, encoding='rgb8', step=9, data=rgb.tobytes()))
        pano.depth.append(Image(height=2, width=3, encoding='32FC1', step=12, data=depth.tobytes()))
    pano.header.stamp.sec = 7
    open(sys.argv[1], 'wb').write(serialize_message(pano))
    d = deserialize_message(open(sys.argv[2], 'rb').read(), DaggerDecision)
    print(json.dumps({'step': d.step, 'x': d.expert_waypoint.x, 'valid': d.label_valid,
                      'yaw_z': d.agent_pose.orientation.z, 'dist': d.expert_geodesic_distance}))
""")


def test_rclpy_bytes_interoperate(tmp_path):
    env = _ros_env()
    if env is None:
        pytest.skip("difnav_msgs is not built (no install/difnav_msgs and none on AMENT_PREFIX_PATH)")
    probe = subprocess.run([sys.executable, "-c", "import rclpy.serialization, difnav_msgs.msg"],
                           env=env, capture_output=True, text=True, timeout=60)
    if probe.returncode != 0:
        pytest.skip(f"rclpy or difnav_msgs not importable: {probe.stderr.strip()[-300:]}")
    store = get_episode_typestore()
    decision = default_message("difnav_msgs/msg/DaggerDecision", store, step=4, label_valid=True,
                               expert_waypoint=point_msg((1.25, 2, 0)),
                               agent_pose=pose_msg((0, 0, 0, 1.0)), expert_geodesic_distance=2.5)
    (tmp_path / "d.cdr").write_bytes(store.serialize_cdr(decision, "difnav_msgs/msg/DaggerDecision"))
    out = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "p.cdr"), str(tmp_path / "d.cdr")],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["step"] == 4 and seen["valid"] is True and seen["x"] == 1.25
    assert seen["yaw_z"] == pytest.approx(np.sin(0.5)) and seen["dist"] == 2.5

    raw = (tmp_path / "p.cdr").read_bytes()
    arrays = panorama_to_numpy(store.deserialize_cdr(raw, "difnav_msgs/msg/Panorama"))
    assert arrays.rgb.shape == (2, 2, 3, 3) and arrays.stamp_ns == 7_000_000_000
    np.testing.assert_array_equal(arrays.rgb[1].reshape(-1), np.arange(18) + 1)
    np.testing.assert_array_equal(arrays.depth[1].reshape(-1), np.arange(6) + 0.5)
    # The raw subscription bytes are recorded as they are and read back.
    with EpisodeBagWriter(tmp_path / "ep") as bag:
        info = default_message("difnav_msgs/msg/EpisodeInfo", store, episode_id="r")
        bag.write("/episode", "difnav_msgs/msg/EpisodeInfo", info, 1)
        bag.write("/panorama", "difnav_msgs/msg/Panorama", raw, 2)
        bag.write("/dagger/decision", "difnav_msgs/msg/DaggerDecision",
                  (tmp_path / "d.cdr").read_bytes(), 3)
    record = read_episode_bag(tmp_path / "ep")
    np.testing.assert_array_equal(record.decisions[0].depth, arrays.depth)
    assert record.decisions[0].expert_waypoint[0] == 1.25


KILLED_WRITER = textwrap.dedent("""
    import os, sys
    import numpy as np
    from difnav_policy.data.bags import EpisodeBagWriter, default_message, numpy_to_panorama
    bag = EpisodeBagWriter(sys.argv[1]).open()
    bag.write('/episode', 'difnav_msgs/msg/EpisodeInfo',
              default_message('difnav_msgs/msg/EpisodeInfo', episode_id='killed'), 1)
    for t in range(2, 40):
        p = numpy_to_panorama(np.zeros((12, 32, 32, 3), np.uint8), np.ones((12, 32, 32)),
                              np.zeros(12), 1.5, 10.0, t)
        bag.write('/panorama', 'difnav_msgs/msg/Panorama', p, t)
    os._exit(3)
""")


def test_killed_writer_leaves_partial_bag_that_is_skipped(tmp_path, caplog):
    write_episode_record(tmp_path / "a_first", make_record(0, decisions=2))
    write_episode_record(tmp_path / "nested" / "c_third", make_record(1, decisions=2),
                         storage="sqlite3")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                         env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(tmp_path / "b_killed")],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 3, out.stderr
    assert (tmp_path / "b_killed.partial").is_dir() and not (tmp_path / "b_killed").exists()
    corrupt = tmp_path / "d_corrupt"
    corrupt.mkdir()
    (corrupt / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9, bogus")
    with caplog.at_level("WARNING"):
        bags = list_episode_bags([tmp_path])
    assert bags == [tmp_path / "a_first", tmp_path / "nested" / "c_third"]
    assert "b_killed.partial" in caplog.text and "d_corrupt" in caplog.text
    with pytest.raises(BagError, match="partial"):
        read_episode_bag(tmp_path / "b_killed.partial")
    with pytest.raises(BagError, match="cannot read"):
        read_episode_bag(corrupt)
    assert [read_episode_bag(b).episode_id for b in bags] == ["ep0", "ep1"]
    with pytest.raises(FileExistsError, match="partial bag of an earlier writer"):
        EpisodeBagWriter(tmp_path / "b_killed").open()


def test_exception_inside_writer_leaves_it_partial(tmp_path):
    with pytest.raises(RuntimeError, match="boom"):
        with EpisodeBagWriter(tmp_path / "ep") as bag:
            bag.write("/episode", "difnav_msgs/msg/EpisodeInfo",
                      default_message("difnav_msgs/msg/EpisodeInfo"), 1)
            raise RuntimeError("boom")
    assert not (tmp_path / "ep").exists() and (tmp_path / "ep.partial").exists()
    assert list_episode_bags([tmp_path]) == []


def test_writer_rejects_wrong_input(tmp_path):
    with EpisodeBagWriter(tmp_path / "ep") as bag:
        with pytest.raises(ValueError, match="unknown message type"):
            bag.write("/x", "difnav_msgs/msg/Nope", b"\x00\x01\x00\x00", 1)
        with pytest.raises(ValueError, match="expected difnav_msgs/msg/EpisodeInfo"):
            bag.write("/episode", "difnav_msgs/msg/EpisodeInfo",
                      default_message("std_msgs/msg/String"), 1)
        with pytest.raises(ValueError, match="not a CDR message"):
            bag.write("/episode", "difnav_msgs/msg/EpisodeInfo", b"hello", 1)
    with pytest.raises(FileExistsError):
        EpisodeBagWriter(tmp_path / "ep").open()
