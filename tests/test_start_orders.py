"""Start orders of the ROS graph, as separate `ros2 run` processes: a navigator that comes up
before the simulator, a simulator or a navigator restarted mid-episode (SIGTERM, as a launch
file or an operator stops them) and a dagger_expert that joins once the episode has begun. In
every order the next episode must end (stop or max_steps)."""

import os
import re
import signal

import pytest
from conftest import spin_until

ENDED = ("stop", "max_steps")


def reliable():
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    return QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)


def listen_for_results(ros_node):
    from difnav_msgs.msg import EpisodeResult

    results = []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable())
    return results


def listen_for_goals(ros_node, topic="waypoint_goal"):
    from geometry_msgs.msg import PoseStamped

    goals = []
    ros_node.create_subscription(PoseStamped, topic, goals.append, reliable())
    return goals


def simulator(processes, name, tiny_dataset, *params):
    return processes.ros2_run(name, "difnav_sim", "simulator", "--ros-args",
                              "-p", f"dataset:={tiny_dataset}", "-p", "width:=32",
                              "-p", "height:=32", "-p", "max_steps:=4", *params)


def navigator(processes, name, tiny_checkpoint, *args):
    # A navigator instructed seconds after the episode's panorama (it loaded late, or it came
    # back after a restart) may find it older than max_panorama_age on a busy machine;
    # staleness is not what these tests are about.
    return processes.ros2_run(name, "difnav_policy", "navigator", "--ros-args",
                              "-p", f"checkpoint:={tiny_checkpoint}",
                              "-p", "max_panorama_age:=0.0", *args)


def episode_started(processes, name):
    return re.search(r"episode \S+ in \S+: ", processes.log(name))


def logs_of(processes, *names):
    def logs():
        return "".join(f"\n----- {name}.log -----\n{processes.log(name)}" for name in names
                       if (processes.log_dir / f"{name}.log").exists())
    return logs


def sigterm(processes, ros_node, name, timeout=30):
    """SIGTERM one process (its group), spinning the probe until it has exited."""
    proc = next(p for n, p, _ in processes.started if n == name)
    os.killpg(proc.pid, signal.SIGTERM)
    assert spin_until(ros_node, lambda: proc.poll() is not None, timeout), processes.log(name)
    return proc.returncode


def ended(results):
    return [r for r in results if r.end_reason in ENDED]


def assert_episode_ends(ros_node, results, logs, timeout=120):
    assert spin_until(ros_node, lambda: bool(ended(results)), timeout), \
        f"no episode ended; results {[r.end_reason for r in results]}" + logs()
    result = ended(results)[0]
    assert result.steps >= 1, logs()
    return result


def start_an_episode_and_decide(processes, ros_node, dataset, checkpoint, goals, logs, max_steps):
    """Simulator and navigator up, one instruction, until the navigator's first decision."""
    simulator(processes, "simulator", dataset, "-p", f"max_steps:={max_steps}")
    navigator(processes, "navigator", checkpoint)
    assert spin_until(ros_node, lambda: episode_started(processes, "simulator")
                      and "loaded checkpoint" in processes.log("navigator"), 120), logs()
    processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    assert spin_until(ros_node, lambda: goals or "decision 1:" in processes.log("navigator"),
                      120), logs()


def test_a_navigator_started_before_the_simulator(processes, ros_node, tiny_dataset,
                                                  tiny_checkpoint):
    results = listen_for_results(ros_node)
    logs = logs_of(processes, "navigator", "simulator", "instruct")
    navigator(processes, "navigator", tiny_checkpoint)
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator"), 120), \
        logs()
    # Only now the simulator (auto start): the navigator is its panorama's first reader.
    simulator(processes, "simulator", tiny_dataset)
    assert spin_until(ros_node, lambda: episode_started(processes, "simulator"), 120), logs()
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    assert_episode_ends(ros_node, results, logs)
    assert instruct.wait(30) == 0, logs()


def test_a_simulator_restarted_mid_episode(processes, ros_node, tiny_dataset, tiny_checkpoint):
    results = listen_for_results(ros_node)
    goals = listen_for_goals(ros_node)
    logs = logs_of(processes, "navigator", "simulator", "instruct", "simulator_2", "instruct_2")
    # A long first episode, so that it is still running when its simulator is stopped.
    start_an_episode_and_decide(processes, ros_node, tiny_dataset, tiny_checkpoint, goals, logs, 500)
    assert sigterm(processes, ros_node, "simulator") == 0, logs()

    # The stopped simulator ends its episode with "shutdown"; then a new one starts its own.
    assert spin_until(ros_node, lambda: any(r.end_reason == "shutdown" for r in results), 10), \
        logs()
    del results[:]
    simulator(processes, "simulator_2", tiny_dataset)
    assert spin_until(ros_node, lambda: episode_started(processes, "simulator_2"), 120), logs()
    instruct = processes.ros2_run("instruct_2", "difnav_policy", "instruct", "walk to the bedroom")
    assert_episode_ends(ros_node, results, logs)
    assert instruct.wait(30) == 0, logs()


def test_a_navigator_restarted_mid_episode(processes, ros_node, tiny_dataset, tiny_checkpoint):
    results = listen_for_results(ros_node)
    goals = listen_for_goals(ros_node)
    logs = logs_of(processes, "simulator", "navigator", "instruct", "navigator_2", "instruct_2")
    start_an_episode_and_decide(processes, ros_node, tiny_dataset, tiny_checkpoint, goals, logs, 8)
    assert sigterm(processes, ros_node, "navigator") == 0, logs()
    # The episode may have ended meanwhile (the navigator stopped, or max_steps); what matters
    # is that a new navigator ends the episode it is instructed in.
    del results[:]

    navigator(processes, "navigator_2", tiny_checkpoint)
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator_2"), 120), \
        logs()
    instruct = processes.ros2_run("instruct_2", "difnav_policy", "instruct", "walk to the bedroom")
    assert_episode_ends(ros_node, results, logs)
    assert instruct.wait(30) == 0, logs()
    assert "decision 1:" in processes.log("navigator_2"), logs()


def test_a_dagger_expert_that_starts_after_the_episode_began(processes, ros_node, tiny_dataset,
                                                             tiny_checkpoint, tmp_path):
    """instruct waits for the navigator itself, not for whichever /instruction reader it
    discovers first (dagger_expert reads it too). As in DAgger, the instruction is the episode's
    own: another one would get a free episode, which has no goal and so no expert labels."""
    from difnav_msgs.msg import EpisodeInfo
    from difnav_policy.data.bags import list_episode_bags, read_episode_bag
    from difnav_common.qos import EPISODE_QOS

    results = listen_for_results(ros_node)
    episodes = []
    ros_node.create_subscription(EpisodeInfo, "episode", episodes.append, EPISODE_QOS)
    bag_dir = tmp_path / "bags"
    logs = logs_of(processes, "simulator", "navigator", "dagger_expert", "instruct")
    simulator(processes, "simulator", tiny_dataset)
    # The navigator as DAgger runs it: its proposals go to the expert, which executes one.
    navigator(processes, "navigator", tiny_checkpoint, "-p", "idle_after_stop:=false",
              "-r", "waypoint_goal:=policy/waypoint_goal", "-r", "stop:=policy/stop")
    assert spin_until(ros_node, lambda: episode_started(processes, "simulator")
                      and "loaded checkpoint" in processes.log("navigator"), 120), logs()
    # Only now the expert: the episode's /episode, panorama and odometry are already out.
    processes.ros2_run("dagger_expert", "difnav_policy", "dagger_expert", "--ros-args",
                       "-p", "alpha:=0.0", "-p", f"bag_dir:={bag_dir}")
    assert spin_until(ros_node, lambda: "bags ->" in processes.log("dagger_expert")
                      and bag_dir.is_dir()
                      and any(p.name.endswith(".partial") for p in bag_dir.iterdir()), 120), logs()
    assert spin_until(ros_node, lambda: bool(episodes), 30), logs()
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", episodes[-1].instruction)
    assert_episode_ends(ros_node, results, logs)
    assert instruct.wait(30) == 0, logs()
    assert spin_until(ros_node, lambda: len(list_episode_bags(bag_dir)) >= 1, 30), logs()
    record = read_episode_bag(list_episode_bags(bag_dir)[0])
    assert record.complete and record.result is not None, logs()
    assert record.result["end_reason"] in ENDED, logs()
    assert record.decisions and all(d.label_valid for d in record.decisions), logs()
