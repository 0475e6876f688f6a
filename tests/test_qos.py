"""QoS of the streams. The navigator's default readers (best effort, volatile) match every
publisher of panoramas and odometry: the simulator's (reliable, transient local), a
diff-drive controller's odometry (reliable, volatile) and a camera's (best effort). A navigator
that starts after the episode began still gets its observation (the simulator re-publishes it,
same stamp, while it waits for a goal), however old it is; a publisher that a chosen reader QoS
cannot match is named in one line with the fix."""

import re
import time

import pytest
from conftest import spin_until


def test_the_simulator_publishes_with_the_policy_nodes_qos():
    """Both ends of every stream take their profile from one home, difnav_common.qos."""
    from difnav_common import qos
    from difnav_policy.nodes import dagger_expert_node
    from difnav_sim.nodes import simulator_node

    for name in ("PANORAMA_QOS", "ODOM_QOS", "COMMAND_QOS", "EPISODE_QOS"):
        assert getattr(simulator_node, name) is getattr(qos, name), name
        assert getattr(dagger_expert_node, name) is getattr(qos, name), name


def compatible(publisher, reader):
    from rclpy.qos import QoSCompatibility, qos_check_compatible

    return qos_check_compatible(publisher, reader)[0] != QoSCompatibility.ERROR


def publisher_profiles():
    """Every reliability x durability a publisher may have, and rclpy's ready-made ones."""
    from rclpy.qos import (QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy,
                           qos_profile_sensor_data)

    profiles = [QoSProfile(depth=10), qos_profile_sensor_data]
    for reliability in (QoSReliabilityPolicy.RELIABLE, QoSReliabilityPolicy.BEST_EFFORT):
        for durability in (QoSDurabilityPolicy.VOLATILE, QoSDurabilityPolicy.TRANSIENT_LOCAL):
            profiles.append(QoSProfile(depth=1, reliability=reliability, durability=durability))
    return profiles


def test_the_default_readers_match_every_publisher():
    from difnav_common import qos

    default = qos.sensor_reader_qos()
    assert default == qos.PANORAMA_SENSOR_QOS == qos.ODOM_SENSOR_QOS and default.depth == 1
    assert all(compatible(p, default) for p in publisher_profiles())
    assert compatible(qos.PANORAMA_QOS, default) and compatible(qos.ODOM_QOS, default)
    # The alternatives match less (what the incompatible-QoS line is for).
    reliable = qos.sensor_reader_qos("reliable", "volatile")
    latched = qos.sensor_reader_qos("best_effort", "transient_local")
    assert sum(compatible(p, reliable) for p in publisher_profiles()) == 3
    assert sum(compatible(p, latched) for p in publisher_profiles()) == 2
    with pytest.raises(ValueError, match="sensor_reliability"):
        qos.sensor_reader_qos("sometimes")


def test_the_incompatible_qos_line_names_the_fix():
    from difnav_common import qos
    from rclpy.qos import QoSPolicyKind

    line = qos.incompatible_qos_message("navigator", "/odom", qos.sensor_reader_qos("reliable"),
                                        QoSPolicyKind.RELIABILITY)
    assert "/odom" in line and "sensor_reliability:=best_effort" in line and "\n" not in line
    line = qos.incompatible_qos_message("navigator", "/panorama",
                                        qos.sensor_reader_qos(durability="transient_local"),
                                        QoSPolicyKind.DURABILITY)
    assert "sensor_durability:=volatile" in line


def test_a_navigator_started_mid_episode_ends_the_episode(processes, ros_node, tiny_dataset,
                                                          tiny_checkpoint):
    """The helper's case: the simulator publishes the episode's first panorama; the navigator
    starts later (a volatile reader: only the re-publication reaches it) and is told what to do
    more than max_panorama_age after that panorama: it still decides on it."""
    from difnav_msgs.msg import EpisodeResult, Panorama
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    results, seen = [], []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    # A first reader of the panoramas (a visualisation) lets the simulator start the episode.
    ros_node.create_subscription(Panorama, "panorama", lambda msg: seen.append(
        (msg.header.stamp.sec, msg.header.stamp.nanosec)), reliable)
    processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"dataset:={tiny_dataset}", "-p", "width:=32", "-p", "height:=32",
                       "-p", "max_steps:=3", "-p", "republish_period:=0.5")
    assert spin_until(ros_node, lambda: re.search(r"episode \S+ in \S+: ", processes.log("simulator")),
                      120), processes.log("simulator")
    first = time.monotonic()
    # While it waits for a goal the simulator re-publishes that observation, with its stamp.
    assert spin_until(ros_node, lambda: len(seen) >= 3, 30), (seen, processes.log("simulator"))
    assert len(set(seen)) == 1, seen

    # Only now the navigator, with its default (volatile) readers.
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "max_panorama_age:=2.0")
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator"), 120), \
        processes.log("navigator")
    spin_until(ros_node, lambda: time.monotonic() - first > 3.0, 5)  # the panorama is > 2 s old
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    logs = lambda: processes.log("simulator") + processes.log("navigator")  # noqa: E731
    assert spin_until(ros_node, lambda: bool(results), 120), logs()
    assert instruct.wait(30) == 0, processes.log("instruct")
    assert results[0].steps >= 1 and results[0].end_reason in ("stop", "max_steps"), logs()
    assert "stale" not in processes.log("navigator"), logs()


ROBOT_PANORAMAS = {"transient_local": "reliable, transient local (panorama_assembler)",
                   "best_effort": "best effort, volatile (a camera driver)"}


@pytest.mark.parametrize("panoramas", sorted(ROBOT_PANORAMAS))
def test_a_default_navigator_decides_within_5_s_on_a_robots_streams(processes, ros_node,
                                                                    tiny_checkpoint, panoramas):
    """Odometry as a diff-drive controller publishes it (default QoS: reliable, volatile) and
    panoramas reliable + transient local or best effort, streamed at 5 Hz, into a navigator
    started with no parameter but its checkpoint: decisions within 5 s."""
    from difnav_msgs.msg import Panorama, StopDecision
    from nav_msgs.msg import Odometry
    from rclpy.qos import (QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy,
                           qos_profile_sensor_data)
    from std_msgs.msg import String
    from test_navigator_node import panorama_and_odometry

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    stops = []
    ros_node.create_subscription(StopDecision, "stop", stops.append, reliable)
    panorama_qos = qos_profile_sensor_data if panoramas == "best_effort" else QoSProfile(
        depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    pano_pub = ros_node.create_publisher(Panorama, "panorama", panorama_qos)
    odom_pub = ros_node.create_publisher(Odometry, "odom", 10)  # what a diff-drive controller does
    instruction_pub = ros_node.create_publisher(String, "instruction", reliable)
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}")
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator")
                      and instruction_pub.get_subscription_count() > 0, 120), \
        processes.log("navigator")
    assert spin_until(ros_node, lambda: pano_pub.get_subscription_count() > 0
                      and odom_pub.get_subscription_count() > 0, 10), \
        f"the navigator's readers do not match {ROBOT_PANORAMAS[panoramas]} panoramas " \
        f"and reliable volatile odometry\n" + processes.log("navigator")

    def stream(instruction, seconds):
        """Publish the instruction, then a robot's streams at 5 Hz until a decision: its time."""
        count = len(stops)
        instruction_pub.publish(String(data=instruction))
        start = time.monotonic()
        while len(stops) == count and time.monotonic() - start < seconds:
            pano, odom = panorama_and_odometry(ros_node)
            odom_pub.publish(odom)
            pano_pub.publish(pano)
            spin_until(ros_node, lambda: len(stops) > count, 0.2)
        return time.monotonic() - start if len(stops) > count else None

    # The first episode's first decision also loads the instruction encoder and warms the model
    # up (seconds on a loaded 2-core machine): it shows the streams match, not how soon.
    cold = stream("walk straight ahead and stop", 60.0)
    assert cold is not None, f"no decision in 60 s ({ROBOT_PANORAMAS[panoramas]} panoramas)\n" + \
        processes.log("navigator")
    warm = stream("turn left and stop at the door", 5.0)
    assert warm is not None, f"no decision within 5 s ({ROBOT_PANORAMAS[panoramas]} " \
        f"panoramas; the first episode's took {cold:.1f} s)\n" + processes.log("navigator")


def test_an_unmatched_publisher_is_named_with_the_fix(processes, ros_node, tiny_checkpoint):
    """A reader made reliable on purpose cannot match a best-effort odometry publisher: the
    navigator says so in one line naming the parameter that fixes it."""
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data

    odom_pub = ros_node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "sensor_reliability:=reliable")
    line = lambda: [ln for ln in processes.log("navigator").splitlines()  # noqa: E731
                    if "cannot be matched" in ln]
    assert spin_until(ros_node, lambda: bool(line()), 120), processes.log("navigator")
    assert "/odom" in line()[0] and "sensor_reliability:=best_effort" in line()[0], line()
    assert odom_pub.get_subscription_count() == 0


def test_with_sensor_qos_the_navigator_takes_a_robots_volatile_streams(processes, ros_node,
                                                                       tiny_checkpoint):
    from difnav_msgs.msg import Panorama, StopDecision
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from std_msgs.msg import String
    from test_navigator_node import panorama_and_odometry

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    stops = []
    ros_node.create_subscription(StopDecision, "stop", stops.append, reliable)
    pano_pub = ros_node.create_publisher(Panorama, "panorama", qos_profile_sensor_data)
    odom_pub = ros_node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
    instruction_pub = ros_node.create_publisher(String, "instruction", reliable)
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "sensor_qos:=true")
    assert spin_until(ros_node, lambda: instruction_pub.get_subscription_count() > 0
                      and pano_pub.get_subscription_count() > 0
                      and odom_pub.get_subscription_count() > 0, 120), processes.log("navigator")
    instruction_pub.publish(String(data="walk straight ahead and stop"))
    # A robot streams: best effort may drop a message, the next one comes a moment later.
    for _ in range(20):
        pano, odom = panorama_and_odometry(ros_node)
        odom_pub.publish(odom)
        pano_pub.publish(pano)
        if spin_until(ros_node, lambda: bool(stops), 3):
            break
    assert stops, processes.log("navigator")
