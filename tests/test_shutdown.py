"""Every node stops on SIGINT and SIGTERM with exit status 0 and no traceback, also while a
callback is running; the cleanup still has a valid context (the simulator publishes the running
episode's result) and dagger_expert closes the bag it records."""

import os
import re
import signal

import pytest
from conftest import spin_until

SIGNALS = [pytest.param(signal.SIGTERM, id="SIGTERM"), pytest.param(signal.SIGINT, id="SIGINT")]


def stop(processes, ros_node, names, signum, timeout=30):
    """Signal the named processes, spinning the probe meanwhile; returns their exit codes."""
    procs = {name: proc for name, proc, _ in processes.started if name in names}
    for proc in procs.values():
        os.killpg(proc.pid, signum)
    assert spin_until(ros_node, lambda: all(p.poll() is not None for p in procs.values()), timeout), \
        {name: processes.log(name) for name in names}
    return {name: proc.returncode for name, proc in procs.items()}


def assert_clean_exit(processes, codes):
    for name, code in codes.items():
        log = processes.log(name)
        assert code == 0, f"{name} exited {code}:\n{log}"
        assert "Traceback" not in log and "context is invalid" not in log, log


def simulator(processes, tiny_dataset, *params):
    return processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                              "-p", f"dataset:={tiny_dataset}", "-p", "width:=32",
                              "-p", "height:=32", *params)


def episode_started(processes):
    return re.search(r"episode \S+ in \S+: ", processes.log("simulator"))


@pytest.mark.parametrize("signum", SIGNALS)
def test_simulator_and_navigator_stop_cleanly_during_an_episode(signum, processes, ros_node,
                                                                 tiny_dataset, tiny_checkpoint):
    simulator(processes, tiny_dataset, "-p", "max_steps:=50")
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}")
    logs = lambda: processes.log("simulator") + processes.log("navigator")  # noqa: E731
    assert spin_until(ros_node, lambda: episode_started(processes)
                      and "loaded checkpoint" in processes.log("navigator"), 120), logs()
    processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    # Signalled while deciding and rendering: the callbacks in flight must finish first.
    assert spin_until(ros_node, lambda: "decision 1:" in processes.log("navigator"), 120), logs()
    assert_clean_exit(processes, stop(processes, ros_node, ("simulator", "navigator"), signum))


@pytest.mark.parametrize("signum", SIGNALS)
def test_the_simulator_publishes_the_running_episodes_result_when_stopped(signum, processes,
                                                                           ros_node, tiny_dataset):
    from difnav_msgs.msg import EpisodeResult, Panorama
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    results = []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    ros_node.create_subscription(Panorama, "panorama", lambda msg: None, reliable)
    goal_pub = ros_node.create_publisher(PoseStamped, "waypoint_goal", reliable)
    simulator(processes, tiny_dataset)
    assert spin_until(ros_node, lambda: episode_started(processes)
                      and goal_pub.get_subscription_count() > 0, 120), processes.log("simulator")
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal_pub.publish(goal)  # signalled at once, most likely while this goal is being rendered
    codes = stop(processes, ros_node, ("simulator",), signum)
    assert_clean_exit(processes, codes)
    assert spin_until(ros_node, lambda: bool(results), 10), processes.log("simulator")
    assert results[-1].end_reason == "shutdown"


@pytest.mark.parametrize("signum", SIGNALS)
def test_dagger_expert_closes_its_bag_and_the_baseline_stops_cleanly(signum, processes, ros_node,
                                                                      tiny_dataset, tmp_path):
    from difnav_policy.data.bags import list_episode_bags, read_episode_bag

    bag_dir = tmp_path / "bags"
    simulator(processes, tiny_dataset)
    # No policy runs: the expert records the episode's start and waits for a decision, bag open.
    processes.ros2_run("dagger_expert", "difnav_policy", "dagger_expert", "--ros-args",
                       "-p", "alpha:=1.0", "-p", f"bag_dir:={bag_dir}")
    processes.ros2_run("baseline", "difnav_policy", "baseline", "--ros-args", "-p", "kind:=forward",
                       "-r", "instruction:=unused_instruction")
    names = ("simulator", "dagger_expert", "baseline")
    assert spin_until(ros_node, lambda: episode_started(processes)
                      and "forward baseline" in processes.log("baseline")
                      and bag_dir.is_dir() and any(p.name.endswith(".partial") for p in bag_dir.iterdir()),
                      120), {name: processes.log(name) for name in names}
    assert_clean_exit(processes, stop(processes, ros_node, ("dagger_expert", "baseline"), signum))
    assert "closed (shutdown)" in processes.log("dagger_expert"), processes.log("dagger_expert")
    assert not [p for p in bag_dir.iterdir() if p.name.endswith(".partial")]
    bags = list_episode_bags(bag_dir)
    assert len(bags) == 1
    record = read_episode_bag(bags[0])
    assert record.complete and record.result is None
