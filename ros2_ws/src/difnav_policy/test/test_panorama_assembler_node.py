"""The panorama_assembler node: in-process with rclpy (cameras' Images and CameraInfo in, a
Panorama of the checkpoint's 12 views out; bad input logged and survived), its QoS, its
parameter files, and a clean stop on SIGINT / SIGTERM."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (QoSCompatibility, QoSDurabilityPolicy, QoSProfile,  # noqa: E402
                       QoSReliabilityPolicy, qos_check_compatible, qos_profile_sensor_data)

from difnav_policy.nodes import panorama_assembler_node as assembler_node  # noqa: E402
from difnav_policy.nodes.panorama_assembler_node import PanoramaAssemblerNode  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config"
NAMES = ("front", "left", "back", "right")
CAM_W, CAM_H, CAM_HFOV = 96, 72, math.radians(110)
DOMAIN = 60 + os.getpid() % 40  # away from other tests' graphs
PREFIX = f"/pa_test_{os.getpid()}"


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def spin_until(executor, predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def camera_info(stamp):
    from sensor_msgs.msg import CameraInfo

    focal = (CAM_W / 2) / math.tan(CAM_HFOV / 2)
    info = CameraInfo(width=CAM_W, height=CAM_H, distortion_model="plumb_bob")
    info.header.stamp = stamp
    info.k = [focal, 0.0, (CAM_W - 1) / 2, 0.0, focal, (CAM_H - 1) / 2, 0.0, 0.0, 1.0]
    info.d = [0.0] * 5
    return info


def image(stamp, array, encoding):
    from sensor_msgs.msg import Image

    array = np.ascontiguousarray(array)
    msg = Image(height=array.shape[0], width=array.shape[1], encoding=encoding,
                step=array.strides[0], is_bigendian=0)
    msg.header.stamp = stamp
    msg.data = array.tobytes()
    return msg


def stamp_of(seconds):
    from builtin_interfaces.msg import Time

    sec = int(seconds)
    return Time(sec=sec, nanosec=int(round((seconds - sec) * 1e9)))


def test_the_node_assembles_four_cameras_and_survives_bad_input(context, capfd):
    from difnav_msgs.msg import Panorama
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import Float32MultiArray

    params = [Parameter("cameras", value=list(NAMES)), Parameter("slop", value=0.02)]
    for name in NAMES:
        params += [Parameter(f"{name}.rgb_topic", value=f"{PREFIX}/{name}/rgb"),
                   Parameter(f"{name}.rgb_info_topic", value=f"{PREFIX}/{name}/info"),
                   Parameter(f"{name}.depth_topic", value=f"{PREFIX}/{name}/depth"),
                   Parameter(f"{name}.depth_info_topic", value="")]  # registered depth
    node = PanoramaAssemblerNode(context=context, parameter_overrides=params,
                                 cli_args=["--ros-args", "-r", f"panorama:={PREFIX}/panorama"])
    probe = rclpy.create_node("pa_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    try:
        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        # half the cameras publish reliable, half best effort (as drivers do): both must match
        qos = {name: reliable if i % 2 else qos_profile_sensor_data for i, name in enumerate(NAMES)}
        rgb_pub = {n: probe.create_publisher(Image, f"{PREFIX}/{n}/rgb", qos[n]) for n in NAMES}
        depth_pub = {n: probe.create_publisher(Image, f"{PREFIX}/{n}/depth", qos[n]) for n in NAMES}
        info_pub = {n: probe.create_publisher(CameraInfo, f"{PREFIX}/{n}/info", qos[n])
                    for n in NAMES}
        panoramas, coverage = [], []
        navigator_qos = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                                   durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        probe.create_subscription(Panorama, f"{PREFIX}/panorama", panoramas.append, navigator_qos)
        probe.create_subscription(Float32MultiArray, "/panorama_assembler/coverage",
                                  coverage.append, navigator_qos)
        publishers = [*rgb_pub.values(), *depth_pub.values(), *info_pub.values()]
        assert spin_until(executor, lambda: all(p.get_subscription_count() for p in publishers)
                          and probe.count_publishers(f"{PREFIX}/panorama"), 20)

        colour = np.zeros((CAM_H, CAM_W, 3), np.uint8)
        colour[...] = (10, 20, 30)
        depth = np.full((CAM_H, CAM_W), 2.0, np.float32)
        depth[:5] = np.nan  # NaN rows: read as max_depth

        def frame(seconds, rgb=None, infos=True, rgb_encoding="rgb8"):
            stamp = stamp_of(seconds)
            for i, name in enumerate(NAMES):
                if infos:
                    info_pub[name].publish(camera_info(stamp))
                # the stamps of one frame differ a little (within slop)
                jitter = stamp_of(seconds + 0.003 * i)
                data = colour if rgb is None or name != "front" else rgb
                encoding = rgb_encoding if name == "front" else "rgb8"
                rgb_pub[name].publish(image(jitter, data, encoding))
                depth_pub[name].publish(image(jitter, depth, "32FC1"))

        def published(count, timeout=10.0):
            return spin_until(executor, lambda: len(panoramas) >= count, timeout)

        # images before any CameraInfo: nothing is published, the reason is logged
        frame(100.0, infos=False)
        spin_until(executor, lambda: False, 0.5)
        assert not panoramas

        for attempt in range(20):  # best effort may drop a message: resend until one is through
            frame(101.0 + attempt * 0.1)
            if published(1, 1.0):
                break
        assert panoramas, capfd.readouterr().err
        msg = panoramas[-1]
        assert msg.header.frame_id == "base_link"
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        # the mean of the set's stamps: the cameras' 0, 3, 6 and 9 ms after the frame's
        assert 101.0 <= stamp <= 103.0 and abs((stamp - 101.0) % 0.1 - 0.0045) < 1e-6
        assert len(msg.rgb) == len(msg.depth) == len(msg.headings) == 12
        np.testing.assert_allclose(msg.headings, np.arange(12) * 2 * math.pi / 12, atol=1e-6)
        assert msg.hfov == pytest.approx(math.pi / 2) and msg.max_depth == pytest.approx(10.0)
        for rgb_image, depth_image in zip(msg.rgb, msg.depth):
            assert (rgb_image.width, rgb_image.height, rgb_image.encoding) == (64, 64, "rgb8")
            assert (depth_image.width, depth_image.height, depth_image.encoding) == \
                (64, 64, "32FC1")
            assert rgb_image.step == 64 * 3 and depth_image.step == 64 * 4
        try:  # the observation contract's own decoder and check accept it (as the navigator)
            from difnav_common.observation import ObservationSpec, decode_panorama
        except ImportError:
            pass
        else:
            ObservationSpec(height=64, width=64).check(decode_panorama(msg))
        view0 = np.frombuffer(bytes(msg.rgb[0].data), np.uint8).reshape(64, 64, 3)
        depth0 = np.frombuffer(bytes(msg.depth[0].data), np.float32).reshape(64, 64)
        assert tuple(view0[32, 32]) == (10, 20, 30)
        assert depth0[32, 32] == pytest.approx(2.0, abs=1e-5)
        assert np.isfinite(depth0).all() and depth0.max() == pytest.approx(10.0)  # NaN, fill
        assert spin_until(executor, lambda: bool(coverage), 5)
        assert len(coverage[-1].data) == 12 and 0.5 < min(coverage[-1].data) <= 1.0

        # bad input: a wrong encoding, a wrong size, a clock jump; the node goes on
        count = len(panoramas)
        frame(110.0, rgb_encoding="yuv422", rgb=np.zeros((CAM_H, CAM_W, 2), np.uint8))
        frame(110.5, rgb=np.zeros((50, 50, 3), np.uint8))
        spin_until(executor, lambda: False, 0.5)
        assert len(panoramas) == count
        for attempt in range(20):
            frame(5.0 + attempt * 0.1)  # the clock went back
            if published(count + 1, 1.0):
                break
        assert len(panoramas) > count
        assert panoramas[-1].header.stamp.sec in range(5, 8)
        err = capfd.readouterr().err
        assert "no CameraInfo yet" in err
        assert "yuv422" in err and "dropping images" in err
        assert "50x50" in err and "dropping a frame" in err
        assert "jumped back" in err
        assert "coverage per view" in err
        assert "Traceback" not in err and "unexpected" not in err
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()


def test_qos_matches_the_navigators_readers_and_any_camera_driver():
    from difnav_common import qos

    def compatible(publisher, reader):
        return qos_check_compatible(publisher, reader)[0] != QoSCompatibility.ERROR

    out = assembler_node.PANORAMA_QOS
    for reliability in qos.SENSOR_RELIABILITY:
        for durability in qos.SENSOR_DURABILITY:
            assert compatible(out, qos.sensor_reader_qos(reliability, durability))
    for driver in (qos_profile_sensor_data,
                   QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE),
                   QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)):
        assert compatible(driver, assembler_node.CAMERA_QOS)


def flatten(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


@pytest.mark.parametrize("name", ["panorama_four_cameras.yaml", "panorama_equirect.yaml"])
def test_params_files_name_described_parameters_that_are_applied(name, tmp_path):
    shipped = yaml.safe_load((CONFIG / name).read_text())["panorama_assembler"]["ros__parameters"]
    values = dict(flatten(shipped))
    changed = dict(shipped, slop=0.125)
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"panorama_assembler": {"ros__parameters": changed}}))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, args=["--ros-args", "--params-file", str(path)])
    defaults_ctx = rclpy.Context()
    rclpy.init(context=defaults_ctx, domain_id=DOMAIN)
    node = defaults = None
    try:
        node = PanoramaAssemblerNode(context=ctx)
        mode = [Parameter("mode", value=shipped["mode"])]
        defaults = PanoramaAssemblerNode(context=defaults_ctx, parameter_overrides=mode)
        assert node.get_parameter("slop").value == 0.125
        for key, value in values.items():
            assert node.has_parameter(key), f"{name}: {key} is not a parameter"
            assert node.describe_parameter(key).description, f"{key} has no description"
            if key != "slop":
                assert node.get_parameter(key).value == value, key
                # the files state the defaults (but mode)
                assert defaults.get_parameter(key).value == value, key
    finally:
        for n in (node, defaults):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=ctx)
        rclpy.try_shutdown(context=defaults_ctx)


def run_node(*params, env=None):
    command = [sys.executable, "-m", "difnav_policy.nodes.panorama_assembler_node", "--ros-args",
               "-r", f"panorama:={PREFIX}/panorama"]
    for param in params:
        command += ["-p", param]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True,
                            env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), **(env or {})})


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_the_node_stops_cleanly_on_a_signal(signum, tmp_path):
    log = tmp_path / "node.log"
    with open(log, "w") as out:
        command = [sys.executable, "-c",
                   "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                   "from difnav_policy.nodes.panorama_assembler_node import main; sys.exit(main())",
                   "--ros-args", "-p", "mode:=equirect", "-p", f"equirect.rgb_topic:={PREFIX}/eq",
                   "-r", f"panorama:={PREFIX}/panorama"]
        proc = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True,
                                env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN)})
        try:
            deadline = time.monotonic() + 30
            while "assembling" not in log.read_text() and time.monotonic() < deadline:
                assert proc.poll() is None, log.read_text()
                time.sleep(0.1)
            assert "assembling" in log.read_text()
            os.kill(proc.pid, signum)
            code = proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    text = log.read_text()
    assert code == 0, text
    assert "Traceback" not in text and "stopping: 0 panoramas published" in text, text


def test_a_bad_parameter_is_a_clear_startup_error():
    proc = run_node("mode:=fisheye")
    output, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, output
    assert "cannot start: mode must be one of cameras, equirect, rotate" in output and "Traceback" not in output
