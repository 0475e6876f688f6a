"""QoS of the streams: the simulator's profiles are the policy nodes'; a navigator that starts
after the episode began still gets that episode's one panorama and odometry (lock-step, both
transient local, else it waits forever: "no odometry yet"); with sensor_qos it takes a robot's
volatile best-effort streams."""

import re

from conftest import spin_until


def test_the_simulator_publishes_with_the_policy_nodes_qos():
    """difnav_sim does not depend on difnav_policy: it keeps copies of the profiles, the same."""
    from difnav_policy.nodes import qos
    from difnav_sim.nodes import simulator_node

    for name in ("PANORAMA_QOS", "ODOM_QOS", "COMMAND_QOS", "EPISODE_QOS"):
        assert getattr(simulator_node, name) == getattr(qos, name), name


def test_the_default_and_the_sensor_readers_match_the_simulator_and_a_robot():
    """Transient local readers get the simulator's last panorama and odometry; the sensor_qos
    readers (best effort, volatile) match both the simulator and a robot's volatile streams."""
    from difnav_policy.nodes import qos
    from rclpy.qos import (QoSCompatibility, QoSProfile, QoSReliabilityPolicy, qos_check_compatible,
                           qos_profile_sensor_data)

    def compatible(publisher, reader):
        return qos_check_compatible(publisher, reader)[0] != QoSCompatibility.ERROR

    robots = (qos_profile_sensor_data, QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    for simulator, default, sensor in ((qos.PANORAMA_QOS, qos.PANORAMA_QOS, qos.PANORAMA_SENSOR_QOS),
                                       (qos.ODOM_QOS, qos.ODOM_QOS, qos.ODOM_SENSOR_QOS)):
        assert compatible(simulator, default) and compatible(simulator, sensor)
        assert all(compatible(robot, sensor) for robot in robots)


def test_a_navigator_started_mid_episode_ends_the_episode(processes, ros_node, tiny_dataset,
                                                          tiny_checkpoint):
    from difnav_msgs.msg import EpisodeResult, Panorama
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    results = []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    # A first reader of the panoramas (a visualisation) lets the simulator start the episode.
    ros_node.create_subscription(Panorama, "panorama", lambda msg: None,
                                 QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE))
    processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"dataset:={tiny_dataset}", "-p", "width:=32", "-p", "height:=32",
                       "-p", "max_steps:=3")
    assert spin_until(ros_node, lambda: re.search(r"episode \S+ in \S+: ", processes.log("simulator")),
                      120), processes.log("simulator")

    # Only now the navigator: the episode's first panorama and odometry are already published.
    # The panorama may be older than max_panorama_age by the time the navigator has loaded on a
    # busy machine; staleness is not what this test is about.
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "max_panorama_age:=0.0")
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator"), 120), \
        processes.log("navigator")
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    logs = lambda: processes.log("simulator") + processes.log("navigator")  # noqa: E731
    assert spin_until(ros_node, lambda: bool(results), 120), logs()
    assert instruct.wait(30) == 0, processes.log("instruct")
    assert results[0].steps >= 1 and results[0].end_reason in ("stop", "max_steps"), logs()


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
