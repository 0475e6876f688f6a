"""The simulator node in its own process serves an episode end to end over ROS."""

import math

import numpy as np
import pytest
from conftest import spin_until

# republish_period 0: these tests count the panoramas (one per goal); re-publication is
# test_qos's.
SIM_ARGS = ("--ros-args", "-p", "split:=train", "-p", "auto_start:=false",
            "-p", "width:=32", "-p", "height:=32", "-p", "max_steps:=60",
            "-p", "republish_period:=0.0")


class SimulatorProbe:
    """Talks to the simulator like a navigator would, from the test process."""

    def __init__(self, node):
        from difnav_msgs.msg import EpisodeResult, Panorama, StopDecision
        from difnav_msgs.srv import OracleWaypoint, StartEpisode
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy

        self.node = node
        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        self.panoramas, self.odometry, self.results = [], [], []
        node.create_subscription(Panorama, "panorama", self.panoramas.append, reliable)
        node.create_subscription(Odometry, "odom", self.odometry.append, reliable)
        node.create_subscription(EpisodeResult, "episode_result", self.results.append, reliable)
        self.goal_pub = node.create_publisher(PoseStamped, "waypoint_goal", reliable)
        self.stop_pub = node.create_publisher(StopDecision, "stop", reliable)
        self.start_client = node.create_client(StartEpisode, "start_episode")
        self.oracle_client = node.create_client(OracleWaypoint, "oracle_waypoint")
        self.PoseStamped, self.StopDecision = PoseStamped, StopDecision
        self.StartEpisode, self.OracleWaypoint = StartEpisode, OracleWaypoint

    def call(self, client, request, timeout=60):
        assert spin_until(self.node, client.service_is_ready, timeout), "service not available"
        future = client.call_async(request)
        assert spin_until(self.node, future.done, timeout), "no service answer"
        return future.result()

    def wait_panorama(self, count, timeout=60):
        assert spin_until(self.node, lambda: len(self.panoramas) >= count, timeout), \
            f"expected {count} panoramas, got {len(self.panoramas)}"
        assert spin_until(self.node, lambda: len(self.odometry) >= count, timeout)

    def send_goal(self, xyz, frame="odom", yaw=0.0):
        goal = self.PoseStamped()
        goal.header.frame_id = frame
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = map(float, xyz)
        goal.pose.orientation.z, goal.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.goal_pub.publish(goal)


@pytest.fixture
def simulator(processes, ros_node, tiny_dataset):
    processes.ros2_run("simulator", "difnav_sim", "simulator", *SIM_ARGS,
                       "-p", f"dataset:={tiny_dataset}")
    probe = SimulatorProbe(ros_node)
    probe.log = lambda: processes.log("simulator")
    return probe


def test_an_episode_end_to_end_following_the_oracle(simulator):
    sim = simulator
    response = sim.call(sim.start_client, sim.StartEpisode.Request())
    assert response.success, response.message + sim.log()
    info = response.episode
    assert info.instruction and len(info.reference_path) >= 2 and info.success_radius == 3.0
    sim.wait_panorama(1)
    pano = sim.panoramas[0]
    assert len(pano.rgb) == 12 and len(pano.depth) == 12
    assert (pano.rgb[0].encoding, pano.depth[0].encoding) == ("rgb8", "32FC1")
    assert (pano.rgb[0].width, pano.rgb[0].height) == (32, 32)
    depth = np.frombuffer(bytes(pano.depth[0].data), np.float32)
    assert np.all(np.isfinite(depth)) and depth.max() <= pano.max_depth + 1e-5

    # Wrong input first: a NaN goal and a goal in an unknown frame are rejected, each still
    # answered with exactly one panorama (lock-step), and the node keeps running.
    sim.send_goal((math.nan, 0.0, 0.0))
    sim.wait_panorama(2)
    sim.send_goal((info.goal.x, info.goal.y, info.goal.z), frame="map")
    sim.wait_panorama(3)
    # A goal at the agent's own position turns it in place to the goal's yaw (discrete TURN).
    from difnav_policy.nodes.conversions import pose_from_odometry
    x, y, z, yaw = pose_from_odometry(sim.odometry[-1])
    sim.send_goal((x, y, z), yaw=yaw + math.pi / 2)
    sim.wait_panorama(4)
    turned = pose_from_odometry(sim.odometry[-1])
    assert np.allclose(turned[:3], (x, y, z), atol=1e-6)
    assert math.remainder(turned[3] - yaw - math.pi / 2, 2 * math.pi) == pytest.approx(0.0, abs=1e-5)

    for step in range(60):
        answer = sim.call(sim.oracle_client, sim.OracleWaypoint.Request(
            pose=sim.odometry[-1].pose.pose, radius=0.5))
        assert answer.success, answer.message
        if answer.stop:
            break
        count = len(sim.panoramas)
        sim.send_goal((answer.waypoint.x, answer.waypoint.y, answer.waypoint.z))
        sim.wait_panorama(count + 1)
        assert len(sim.panoramas) == count + 1, "more than one panorama for one goal"
    else:
        pytest.fail("the oracle never stopped within 60 steps")
    stop = sim.StopDecision(stop=True)
    stop.header.frame_id = "odom"
    sim.stop_pub.publish(stop)
    assert spin_until(sim.node, lambda: bool(sim.results), 30), sim.log()
    result = sim.results[-1]
    assert result.episode_id == info.episode_id and result.end_reason == "stop"
    assert result.success and result.spl > 0.8, (result.navigation_error, result.spl)
    assert result.rejected_goals == 2
    assert len(result.trajectory) == result.steps + 1 and result.steps == step + 1


def test_unknown_episode_and_oracle_without_episode_fail_gracefully(simulator):
    sim = simulator
    answer = sim.call(sim.oracle_client, sim.OracleWaypoint.Request(radius=0.5))
    assert not answer.success and "no episode" in answer.message
    response = sim.call(sim.start_client, sim.StartEpisode.Request(episode_id="no-such-episode"))
    assert not response.success and "no-such-episode" in response.message
    response = sim.call(sim.start_client, sim.StartEpisode.Request())
    assert response.success, sim.log()


def test_missing_dataset_is_a_clear_startup_error(processes, tmp_path):
    proc = processes.ros2_run("bad_sim", "difnav_sim", "simulator", "--ros-args",
                              "-p", f"dataset:={tmp_path / 'nothing_here'}")
    proc.wait(timeout=120)
    assert proc.returncode == 2
    assert "nothing_here" in processes.log("bad_sim")


def test_two_render_workers_give_the_same_panorama(processes, ros_node, tiny_dataset):
    """render_workers:=2 forks renderer processes; the node still serves identical panoramas."""
    images = []
    for workers in (1, 2):
        name = f"sim_workers_{workers}"
        processes.ros2_run(name, "difnav_sim", "simulator", *SIM_ARGS,
                           "-p", f"dataset:={tiny_dataset}", "-p", f"render_workers:={workers}")
        probe = SimulatorProbe(ros_node)
        response = probe.call(probe.start_client, probe.StartEpisode.Request(episode_id="0"))
        assert response.success, processes.log(name)
        probe.wait_panorama(1)
        images.append(bytes(probe.panoramas[-1].rgb[5].data) + bytes(probe.panoramas[-1].depth[5].data))
        processes.stop_all()
        processes.started.clear()
    assert images[0] == images[1]
