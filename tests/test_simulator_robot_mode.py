"""The simulator's robot mode (mode:=robot) across packages and processes: its cameras, put back
together by difnav_policy's panorama assembler, give the lock-step panorama; as its own process
it turns cmd_vel into odometry in simulated time on /clock, streams Image + CameraInfo, scores an
episode on /stop and stops cleanly on SIGTERM; with the waypoint_follower (use_sim_time) it drives
to a goal."""

import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import spin_until

ROOT = Path(__file__).resolve().parents[1]
ROBOT_PARAMS = ROOT / "ros2_ws" / "src" / "difnav_sim" / "config" / "simulator_robot.yaml"


@pytest.fixture(scope="module")
def robot_dataset(tmp_path_factory):
    """One open-area scene, short routes (enough for a robot to drive about in)."""
    from difnav_sim.tasks.dataset import make_dataset

    out = tmp_path_factory.mktemp("robot_dataset")
    make_dataset(out, categories=["open_area"], scenes_per_category=1, episodes_per_scene=2, seed=2,
                 min_distance=4.0, max_distance=12.0, progress=False)
    return out


def assemble(frames, cameras, view, projection_distance=0.0):
    from difnav_policy.robot.assembler import (CameraPose, EquirectCamera, PinholeCamera,
                                               SourceCamera, SourceImage, build_maps)

    sources = []
    for spec in cameras:
        pose = CameraPose(spec.x, spec.y, spec.z, spec.yaw, spec.pitch, spec.roll)
        model = (EquirectCamera(spec.width, spec.height) if spec.model == "equirect"
                 else PinholeCamera(spec.width, spec.height, *spec.intrinsics()))
        sources.append(SourceCamera(spec.name, pose, rgb=model, depth=model))
    maps = build_maps(view, sources, projection_distance)
    return maps.assemble([SourceImage.from_array(f.rgb, "rgb8") for f in frames],
                         [SourceImage.from_array(f.depth, "32FC1") for f in frames])


@pytest.mark.parametrize("rig", ["four_cameras", "equirect"])
def test_the_rig_reassembled_is_the_lock_step_panorama(rig):
    """Conventions end to end: yaw direction, image orientation, intrinsics, depth kind."""
    from difnav_policy.robot.assembler import ViewSpec
    from difnav_sim.bench_render import viewpoint
    from difnav_sim.rendering.cameras import CameraSpec, RigRenderer
    from difnav_sim.rendering.panorama import PanoramaRenderer
    from difnav_sim.scenes.procedural import generate_scene

    scene = generate_scene("open_area", seed=0)
    pose = viewpoint(scene.annotations)
    if rig == "equirect":
        cameras = [CameraSpec("equirect", model="equirect", width=512, height=256)]
    else:
        cameras = [CameraSpec(name, width=128, height=96, yaw=math.radians(yaw))
                   for name, yaw in (("front", 0), ("left", 90), ("back", 180), ("right", 270))]
    frames = RigRenderer(scene.mesh, cameras).render(pose)
    view = ViewSpec(num_views=12, width=32, height=32, hfov=math.pi / 2, max_depth=10.0)
    rgb, depth, coverage = assemble(frames, cameras, view)
    reference = PanoramaRenderer(scene.mesh, width=32, height=32, num_views=12).render(pose)
    if rig == "equirect":
        assert coverage.min() == 1.0
    else:  # 4:3 at 90 deg: 74 deg vertically, the top and bottom bands of each view are not seen
        assert 0.7 < coverage.mean() < 0.85
    seen = depth < view.max_depth - 1e-3
    if rig != "equirect":
        seen &= np.abs(np.arange(32) - 15.5)[None, :, None] < 12  # rows the cameras see
    error = np.abs(depth - reference.depth)[seen]
    assert seen.mean() > 0.5
    assert np.median(error) < 0.02 and np.mean(error < 0.1) > 0.9, (np.median(error), np.mean(error < 0.1))
    colour = np.abs(rgb.astype(int) - reference.rgb.astype(int)).max(axis=-1)[seen]
    assert np.median(colour) <= 2


def test_the_robot_params_file_names_declared_parameters_and_their_defaults(robot_dataset, tmp_path):
    import rclpy
    from difnav_sim.nodes.simulator_node import SimulatorNode

    shipped = yaml.safe_load(ROBOT_PARAMS.read_text())["simulator"]["ros__parameters"]
    assert shipped["mode"] == "robot"
    flat = {}
    for key, value in shipped.items():
        if isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            flat[key] = value
    changed = {**shipped, "dataset": str(robot_dataset), "split": "train", "auto_start": False,
               "camera_rate": 5.0}
    params_file = tmp_path / "robot.yaml"
    params_file.write_text(yaml.safe_dump({"simulator": {"ros__parameters": changed}}))
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)])
    try:
        node = SimulatorNode()
        try:
            assert node.robot is not None and node.robot.sim.config.camera_every == 10
            for key, value in flat.items():
                assert node.has_parameter(key), f"{key} is not a parameter of the simulator"
                assert node.describe_parameter(key).description, f"{key} has no description"
                if key in ("mode", "dataset", "split", "auto_start", "camera_rate"):
                    continue
                declared = node.get_parameter(key).value
                if isinstance(value, float):
                    assert declared == pytest.approx(value), key
                else:
                    assert list(declared) == value if isinstance(value, list) else declared == value, key
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


class RobotProbe:
    """Listens to the robot-mode simulator in namespace ns and talks to it, from the test."""

    def __init__(self, node, ns):
        from difnav_msgs.msg import EpisodeInfo, EpisodeResult, StopDecision
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import Odometry
        from rclpy.qos import (QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy,
                               qos_profile_sensor_data)
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image

        self.node, self.ns = node, ns
        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        self.got = {k: [] for k in ("odom", "clock", "rgb", "depth", "rgb_info", "depth_info",
                                    "episode", "result")}
        sub = node.create_subscription
        sensor = qos_profile_sensor_data
        sub(Odometry, f"{ns}/odom", self.got["odom"].append, sensor)
        sub(Clock, f"{ns}/clock", self.got["clock"].append, sensor)
        camera = f"{ns}/camera_front"
        sub(Image, f"{camera}/color/image_raw", self.got["rgb"].append, sensor)
        sub(Image, f"{camera}/depth/image_rect_raw", self.got["depth"].append, sensor)
        sub(CameraInfo, f"{camera}/color/camera_info", self.got["rgb_info"].append, sensor)
        sub(CameraInfo, f"{camera}/depth/camera_info", self.got["depth_info"].append, sensor)
        sub(EpisodeInfo, f"{ns}/episode", self.got["episode"].append, latched)
        sub(EpisodeResult, f"{ns}/episode_result", self.got["result"].append, reliable)
        self.cmd_pub = node.create_publisher(Twist, f"{ns}/cmd_vel", reliable)
        self.stop_pub = node.create_publisher(StopDecision, f"{ns}/stop", reliable)
        self.goal_pub = node.create_publisher(PoseStamped, f"{ns}/waypoint_goal", reliable)
        self.Twist, self.StopDecision, self.PoseStamped = Twist, StopDecision, PoseStamped

    def wait(self, what, predicate=None, timeout=30.0):
        predicate = predicate or (lambda items: bool(items))
        return spin_until(self.node, lambda: predicate(self.got[what]), timeout)

    def cmd_vel(self, v, w=0.0):
        msg = self.Twist()
        msg.linear.x, msg.angular.z = float(v), float(w)
        self.cmd_pub.publish(msg)


def seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_of(odometry):
    q = odometry.pose.pose.orientation
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def robot_simulator(processes, ns, dataset, *extra):
    """The simulator in robot mode, rig rotate (one forward 64x48 camera) on topics inside ns."""
    camera = "camera_front"
    args = ["--ros-args", "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock",
            "-p", "mode:=robot", "-p", f"dataset:={dataset}", "-p", "split:=train",
            "-p", "rig:=rotate", "-p", "front.width:=64", "-p", "front.height:=48",
            "-p", f"front.rgb_topic:={camera}/color/image_raw",
            "-p", f"front.rgb_info_topic:={camera}/color/camera_info",
            "-p", f"front.depth_topic:={camera}/depth/image_rect_raw",
            "-p", f"front.depth_info_topic:={camera}/depth/camera_info", *extra]
    return processes.ros2_run("simulator", "difnav_sim", "simulator", *args)


def test_robot_mode_streams_in_simulated_time_scores_on_stop_and_stops_cleanly(
        processes, ros_node, robot_dataset):
    ns = f"/robot_mode_{os.getpid()}"
    proc = robot_simulator(processes, ns, robot_dataset)
    log = lambda: processes.log("simulator")  # noqa: E731
    probe = RobotProbe(ros_node, ns)
    got = probe.got
    assert probe.wait("episode", timeout=60), log()
    assert probe.wait("odom") and probe.wait("clock") and probe.wait("rgb") and probe.wait("depth"), log()
    assert probe.wait("rgb_info") and probe.wait("depth_info"), log()
    rgb, depth, info = got["rgb"][-1], got["depth"][-1], got["rgb_info"][-1]
    assert (rgb.width, rgb.height, rgb.encoding) == (64, 48, "rgb8")
    assert (depth.width, depth.height, depth.encoding) == (64, 48, "32FC1")
    assert (info.width, info.height) == (64, 48) and info.k[0] == pytest.approx(32.0)
    assert info.k[2] == pytest.approx(31.5) and info.k[5] == pytest.approx(23.5)
    assert got["depth_info"][-1].k[0] == pytest.approx(32.0)
    values = np.frombuffer(bytes(depth.data), np.float32)
    assert np.all(np.isfinite(values)) and values.max() <= 10.0 + 1e-5 and values.min() > 0
    assert seconds(rgb.header.stamp) == seconds(depth.header.stamp) == seconds(info.header.stamp)
    assert round(seconds(rgb.header.stamp) / 0.1, 6).is_integer()  # 10 Hz of simulated time
    # simulated time on /clock, odometry stamped with it, every 20 ms
    clock = [seconds(c.clock) for c in got["clock"]]
    assert all(b > a for a, b in zip(clock, clock[1:]))
    stamps = [seconds(o.header.stamp) for o in got["odom"][-10:]]
    ticks = np.diff(stamps) / 0.02  # best effort may drop one: whole ticks apart
    assert np.all(ticks >= 1 - 1e-6) and np.allclose(ticks, np.round(ticks), atol=1e-4)
    odometry = got["odom"][-1]
    assert (odometry.header.frame_id, odometry.child_frame_id) == ("odom", "base_link")
    start = odometry.pose.pose.position
    start = np.array([start.x, start.y])
    yaw = yaw_of(odometry)
    # a NaN command is ignored with a log line
    probe.cmd_vel(math.nan)
    assert spin_until(ros_node, lambda: "cmd_vel ignored" in log(), 10), log()
    # forward at 0.4 m/s for 1 s of simulated time (commands every 0.1 s of wall time)
    t0 = seconds(got["clock"][-1].clock)

    def drove():
        probe.cmd_vel(0.4)
        return seconds(got["clock"][-1].clock) > t0 + 1.0

    assert spin_until(ros_node, drove, 30), log()
    assert probe.wait("odom", lambda o: abs(o[-1].twist.twist.linear.x - 0.4) < 1e-6)
    # stale: no command for 0.5 s of simulated time stops the robot
    t1 = seconds(got["clock"][-1].clock)
    assert probe.wait("odom", lambda o: seconds(o[-1].header.stamp) > t1 + 1.0)
    assert abs(got["odom"][-1].twist.twist.linear.x) < 1e-9
    p = got["odom"][-1].pose.pose.position
    moved = np.array([p.x, p.y]) - start
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    along, across = moved @ heading, moved @ np.array([-heading[1], heading[0]])
    # 1 s at 0.4 m/s, then the last command for at most cmd_vel_timeout more
    assert 0.35 < along < 0.8 and abs(across) < 0.05, moved
    # two decisions on /waypoint_goal are counted (not executed), then /stop scores the episode
    for _ in range(2):
        goal = probe.PoseStamped()
        goal.header.frame_id = "odom"
        goal.pose.position.x, goal.pose.position.y = float(start[0]), float(start[1])
        goal.pose.orientation.w = 1.0
        probe.goal_pub.publish(goal)
    spin_until(ros_node, lambda: False, 0.5)
    stop = probe.StopDecision(stop=True)
    stop.header.frame_id = "odom"
    probe.stop_pub.publish(stop)
    assert probe.wait("result", timeout=20), log()
    result = got["result"][-1]
    info = got["episode"][-1]
    assert result.episode_id == info.episode_id and result.end_reason == "stop"
    assert result.steps == 2 and len(result.trajectory) >= 2
    assert result.trajectory_length == pytest.approx(along, abs=0.1)
    assert seconds(result.header.stamp) > t1  # simulated time, not the wall clock
    assert not result.success or result.navigation_error <= 3.0

    os.killpg(proc.pid, signal.SIGTERM)
    assert spin_until(ros_node, lambda: proc.poll() is not None, 20), log()
    assert proc.returncode == 0 and "Traceback" not in log(), log()


def test_the_waypoint_follower_drives_the_robot_to_a_goal_in_simulated_time(
        processes, ros_node, robot_dataset):
    ns = f"/robot_loop_{os.getpid()}"
    robot_simulator(processes, ns, robot_dataset)
    processes.ros2_run("follower", "difnav_policy", "waypoint_follower", "--ros-args",
                       "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock",
                       "-p", "use_sim_time:=true", "-p", "align_heading:=false")
    log = lambda: processes.log("simulator") + processes.log("follower")  # noqa: E731
    probe = RobotProbe(ros_node, ns)
    got = probe.got
    assert probe.wait("episode", timeout=60) and probe.wait("odom"), log()
    assert spin_until(ros_node, lambda: probe.goal_pub.get_subscription_count() >= 2
                      and "following" in processes.log("follower"), 60), log()
    info = got["episode"][-1]
    start = np.array([info.start.position.x, info.start.position.y])
    path = np.array([[p.x, p.y] for p in info.reference_path])
    far = np.linalg.norm(path - start, axis=1)
    target = path[np.argmax(far >= 1.0)] if (far >= 1.0).any() else path[-1]
    goal = probe.PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x, goal.pose.position.y = (float(v) for v in target)
    goal.pose.position.z = float(info.start.position.z)
    goal.pose.orientation.w = 1.0
    probe.goal_pub.publish(goal)

    def distance():
        p = got["odom"][-1].pose.pose.position
        return float(np.hypot(p.x - target[0], p.y - target[1]))

    assert spin_until(ros_node, lambda: distance() < 0.3, 45), (distance(), log())
    spin_until(ros_node, lambda: False, 1.0)
    assert distance() < 0.3 and abs(got["odom"][-1].twist.twist.linear.x) < 0.05, log()
