"""Robot bags (only standard topics: Image + CameraInfo, Odometry, /instruction) as training data:
detection, labels along the recorded path, panoramas, errors, and `train --bags` on one."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin

from difnav_policy.cli.train import main
from difnav_policy.data.bags import (
    default_message,
    get_episode_typestore,
    header,
    list_episode_bags,
    pose_msg,
    write_episode_record,
)
from difnav_policy.data.robot_bags import (
    RobotBagError,
    RobotBagOptions,
    is_robot_bag,
    list_robot_bags,
    load_rig,
    read_robot_bag,
)
from difnav_policy.data.samples import build_samples
from difnav_policy.resources import package_share_file

RIG = package_share_file("config/panorama_four_cameras.yaml")
CAMERAS = ("front", "left", "back", "right")
COLOURS = {"front": (250, 0, 0), "left": (0, 250, 0), "back": (0, 0, 250), "right": (250, 250, 0)}
SPEED = 0.5  # m/s
RADIUS = 0.5  # of the left turn [m]
STRAIGHT1, STRAIGHT2 = 1.0, 0.5
LENGTH = STRAIGHT1 + RADIUS * math.pi / 2 + STRAIGHT2


def path_pose(s):
    """(x, y, yaw) at arc length s: 1 m along +x, a quarter left turn of radius 0.5, 0.5 m on."""
    s = min(max(s, 0.0), LENGTH)
    if s <= STRAIGHT1:
        return s, 0.0, 0.0
    a = (s - STRAIGHT1) / RADIUS
    if a <= math.pi / 2:
        return STRAIGHT1 + RADIUS * math.sin(a), RADIUS - RADIUS * math.cos(a), a
    rest = s - STRAIGHT1 - RADIUS * math.pi / 2
    return STRAIGHT1 + RADIUS, RADIUS + rest, math.pi / 2


def write_robot_bag(path, cameras=CAMERAS, instruction="go forward then turn left", infos=True,
                    odometry=True, size=(32, 24), hfov=math.radians(100), wait_s=0.5):
    """A small robot bag: the rig's cameras (one flat colour each, depth 2 m) at 10 Hz with
    CameraInfo, /odom at 50 Hz along path_pose at SPEED after wait_s standing, /instruction."""
    store = get_episode_typestore()
    T = store.types
    width, height = size
    focal = (width / 2) / math.tan(hfov / 2)
    duration = wait_s + LENGTH / SPEED + 0.5
    start = 5_000_000_000
    with Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP) as w:
        def conn(topic, msgtype):
            return w.add_connection(topic, msgtype, typestore=store)

        odom_c = conn("/odom", "nav_msgs/msg/Odometry")
        instr_c = conn("/instruction", "std_msgs/msg/String") if instruction else None
        cam_c = {n: (conn(f"/camera_{n}/color/image_raw", "sensor_msgs/msg/Image"),
                     conn(f"/camera_{n}/depth/image_rect_raw", "sensor_msgs/msg/Image"),
                     conn(f"/camera_{n}/color/camera_info", "sensor_msgs/msg/CameraInfo"),
                     conn(f"/camera_{n}/depth/camera_info", "sensor_msgs/msg/CameraInfo"))
                 for n in cameras}
        if instr_c is not None:
            w.write(instr_c, start, store.serialize_cdr(T["std_msgs/msg/String"](data=instruction),
                                                        "std_msgs/msg/String"))
        messages = []
        for i in range(int(duration * 50) + 1):
            t = start + i * 20_000_000
            if odometry:
                x, y, yaw = path_pose((i * 0.02 - wait_s) * SPEED)
                msg = default_message("nav_msgs/msg/Odometry", store, header=header(t, "odom", store),
                                      child_frame_id="base_link",
                                      pose=default_message("geometry_msgs/msg/PoseWithCovariance",
                                                           store, pose=pose_msg((x, y, 0.0, yaw), store)))
                messages.append((t, odom_c, msg, "nav_msgs/msg/Odometry"))
            if i % 5 == 0:
                for n in cameras:
                    rgb_c, depth_c, rgb_info_c, depth_info_c = cam_c[n]
                    pixels = np.zeros((height, width, 3), np.uint8)
                    pixels[:] = COLOURS[n]
                    image = default_message("sensor_msgs/msg/Image", store,
                                            header=header(t, f"camera_{n}", store), height=height,
                                            width=width, encoding="rgb8", step=width * 3,
                                            data=pixels.reshape(-1))
                    depth = default_message("sensor_msgs/msg/Image", store,
                                            header=header(t + 1_000_000, f"camera_{n}", store),
                                            height=height, width=width, encoding="32FC1",
                                            step=width * 4,
                                            data=np.full((height, width), 2.0, "<f4").view(np.uint8).reshape(-1))
                    messages.append((t, rgb_c, image, "sensor_msgs/msg/Image"))
                    messages.append((t + 1_000_000, depth_c, depth, "sensor_msgs/msg/Image"))
                    if infos:
                        k = np.array([focal, 0, (width - 1) / 2, 0, focal, (height - 1) / 2, 0, 0, 1],
                                     np.float64)
                        info = default_message("sensor_msgs/msg/CameraInfo", store,
                                               header=header(t, f"camera_{n}", store), height=height,
                                               width=width, distortion_model="plumb_bob",
                                               d=np.zeros(5), k=k)
                        messages.append((t, rgb_info_c, info, "sensor_msgs/msg/CameraInfo"))
                        messages.append((t, depth_info_c, info, "sensor_msgs/msg/CameraInfo"))
        for t, c, msg, msgtype in sorted(messages, key=lambda m: m[0]):
            w.write(c, t, store.serialize_cdr(msg, msgtype))
    return Path(path)


@pytest.fixture(scope="module")
def robot_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("robot")
    write_robot_bag(root / "route1")
    return root


def options():
    return RobotBagOptions(rig=RIG)


def test_detection(robot_dir, tmp_path):
    from test_train import episode  # noqa: F401  (an episode bag beside it)
    write_episode_record(tmp_path / "ep0", episode(0, np.random.default_rng(0)))
    shutil.copytree(robot_dir / "route1", tmp_path / "route1")
    assert is_robot_bag(tmp_path / "route1")
    assert not is_robot_bag(tmp_path / "ep0")
    assert list_robot_bags(tmp_path) == [tmp_path / "route1"]
    assert list_episode_bags(tmp_path) == [tmp_path / "ep0"]


def test_labels_along_path(robot_dir):
    record = read_robot_bag(robot_dir / "route1", options(), spacing=0.5)
    decisions = record.decisions
    # decisions at s = 0, 0.5, 1.0, 1.5, 2.0 and the end (2.285 m: 0.285 >= spacing / 2 from 2.0)
    assert len(decisions) == 6
    assert record.instruction == "go forward then turn left"
    assert record.complete and record.geodesic_distance == pytest.approx(LENGTH, abs=0.02)
    samples = build_samples([record], history_len=3, history_form="latest", sparse_stride=4)
    assert len(samples) == 6
    for k, (d, sample) in enumerate(zip(decisions, samples)):
        # the pose is the odometry at the panorama (10 Hz frames: within 0.05 m of the point)
        s = min(k * 0.5, LENGTH)
        assert math.dist(d.pose[:2], path_pose(s)[:2]) < 0.06
        # the arc length at that pose, then the path's pose 0.5 m further, in the robot frame
        s_here = min(range(2000), key=lambda i: math.dist(path_pose(i * LENGTH / 1999)[:2], d.pose[:2])) \
            * LENGTH / 1999
        ahead = path_pose(s_here + 0.5)
        x, y, yaw = d.pose[0], d.pose[1], d.pose[3]
        dx, dy = ahead[0] - x, ahead[1] - y
        expected = (math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy)
        last = k == len(decisions) - 1
        if last:
            assert np.linalg.norm(sample.action[0]) < 0.03
        else:
            assert sample.action[0] == pytest.approx(expected, abs=0.02)
        assert sample.stop == last
        assert sample.distance == pytest.approx(0.0 if last else LENGTH - s_here, abs=0.03)
    # the straight start: 0.5 m forward; at s = 1.0 the turn is ahead: forward and to the left
    assert samples[0].action[0] == pytest.approx((0.5, 0.0), abs=0.02)
    assert samples[2].action[0][1] > 0.15


def test_panoramas(robot_dir):
    record = read_robot_bag(robot_dir / "route1", options(), num_views=12, max_depth=10.0)
    d = record.decisions[0]
    assert d.rgb.shape == (12, 64, 64, 3) and d.rgb.dtype == np.uint8
    assert d.depth.shape == (12, 64, 64) and d.depth.dtype == np.float32
    assert d.headings.shape == (12,)
    # view i looks at i * 30 deg CCW: view 0 the front camera, 3 left, 6 back, 9 right
    for view, camera in ((0, "front"), (3, "left"), (6, "back"), (9, "right")):
        assert tuple(d.rgb[view, 32, 32]) == COLOURS[camera]
        assert d.depth[view, 32, 32] == pytest.approx(2.0, abs=1e-4)
    assert read_robot_bag(robot_dir / "route1", options(), num_views=4).decisions[0].rgb.shape[0] == 4
    assert read_robot_bag(robot_dir / "route1", options(), images=False).decisions[0].rgb is None


def test_instruction_sidecar_wins(robot_dir, tmp_path):
    bag = shutil.copytree(robot_dir / "route1", tmp_path / "route1")
    (bag / "instruction.txt").write_text("walk to the kitchen\n")
    assert read_robot_bag(bag, options(), images=False).instruction == "walk to the kitchen"


@pytest.mark.parametrize("case, words", [
    ("no_rig", "--robot-rig"),
    ("no_info", "CameraInfo"),
    ("no_odom", "odometry"),
    ("no_instruction", "instruction.txt"),
    ("camera_absent", "camera back"),
])
def test_clear_errors(tmp_path, case, words):
    kwargs = dict(no_info=dict(infos=False), no_odom=dict(odometry=False),
                  no_instruction=dict(instruction=""),
                  camera_absent=dict(cameras=("front", "left", "right"))).get(case, {})
    bag = write_robot_bag(tmp_path / "bag", **kwargs)
    opts = RobotBagOptions() if case == "no_rig" else options()
    assert is_robot_bag(bag)  # detected, so that reading it says what is missing
    with pytest.raises(RobotBagError, match=words):
        read_robot_bag(bag, opts, images=False)


def test_rig_file():
    rig = load_rig(RIG, num_views=6, max_depth=5.0)
    assert [c.name for c in rig.cameras] == list(CAMERAS)
    assert rig.view.num_views == 6 and rig.view.max_depth == 5.0
    assert rig.cameras[1].pose.yaw == pytest.approx(math.pi / 2)
    equirect = load_rig(package_share_file("config/panorama_equirect.yaml"))
    assert equirect.cameras[0].equirect
    assert rig.fill == equirect.fill == "nearest"  # the node's default: the panoramas it publishes


def test_rig_file_fill_is_read_and_checked(tmp_path):
    import yaml

    params = yaml.safe_load(RIG.read_text())
    node = next(iter(params))
    params[node]["ros__parameters"]["fill"] = "miss"
    miss = tmp_path / "miss.yaml"
    miss.write_text(yaml.safe_dump(params))
    assert load_rig(miss).fill == "miss"
    params[node]["ros__parameters"]["fill"] = "black"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(params))
    with pytest.raises(RobotBagError, match="fill must be one of miss, nearest"):
        load_rig(bad)


def test_train_on_robot_bags(robot_dir, tmp_path, caplog):
    import json
    from test_train import small_config

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        config = tmp_path / "tiny.json"
        config.write_text(json.dumps(small_config().to_dict()))
        out = tmp_path / "robot.pt"
        common = ["--bags", str(robot_dir), "--out", str(out), "--config", str(config),
                  "--steps", "2", "--batch-size", "4", "--cache-dir", str(tmp_path / "cache")]
        assert main(common + ["--robot-rig", str(RIG)]) == 0
        assert out.is_file()
        # a robot bag without a rig: an error naming the fix, exit status 2, no traceback
        assert main(common) == 2
        assert "--robot-rig" in caplog.text
    finally:
        torch.set_num_threads(threads)
