"""A user's own instruction gets a free episode (no goal, nothing scored), while the episode's
own instruction, sent after /start_episode as evaluate and dagger do, is scored. Simulator and
navigator are separate `ros2 run` processes; the user instructs with `instruct`."""

import math
import re

from conftest import spin_until

USER = "walk past the red sofa and stop next to the fridge"


def free_lines(log):
    """The lines about free episodes (the dataset episode's start line only mentions them)."""
    return [line for line in log.splitlines() if "free-" in line or "is not the one" in line]


def test_a_user_instruction_gets_a_free_episode_and_the_episodes_own_is_scored(
        processes, ros_node, tiny_dataset, tiny_checkpoint):
    from difnav_msgs.msg import EpisodeInfo, EpisodeResult
    from difnav_msgs.srv import StartEpisode
    from difnav_common.qos import EPISODE_QOS
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from std_msgs.msg import String

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    results, episodes = [], []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    ros_node.create_subscription(EpisodeInfo, "episode", episodes.append, EPISODE_QOS)
    instruction_pub = ros_node.create_publisher(String, "instruction", reliable)
    start_client = ros_node.create_client(StartEpisode, "start_episode")
    processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"dataset:={tiny_dataset}", "-p", "width:=32", "-p", "height:=32",
                       "-p", "max_steps:=3")
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "max_panorama_age:=0.0")
    sim_log = lambda: processes.log("simulator")  # noqa: E731
    logs = lambda: sim_log() + processes.log("navigator")  # noqa: E731
    assert spin_until(ros_node, lambda: re.search(r"episode \S+ in \S+: ", sim_log())
                      and "loaded checkpoint" in processes.log("navigator"), 120), logs()
    # The start of the dataset episode says what is scored against what.
    first = re.search(r"episode (\S+) in \S+: SR and SPL score where the agent ends against its "
                      r"goal \([^)]*\) \(success radius [0-9.]+ m, [0-9.]+ m from the start\) for "
                      r"its own instruction '.*'; any other instruction on /instruction starts a "
                      r"free episode", sim_log())
    assert first, sim_log()

    # 1. The user's own instruction: a free episode, from the start pose, with no goal.
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", USER)
    assert spin_until(ros_node, lambda: any(r.episode_id == "free-1" for r in results), 120), \
        logs() + processes.log("instruct")
    assert instruct.wait(30) == 0, processes.log("instruct")
    free = next(r for r in results if r.episode_id == "free-1")
    assert free.end_reason in ("stop", "max_steps") and free.steps >= 1, logs()
    assert not free.success and math.isnan(free.spl) and math.isnan(free.navigation_error)
    assert [r.episode_id for r in results] == ["free-1"], "the replaced episode is not scored"
    assert spin_until(ros_node, lambda: any(e.episode_id == "free-1" for e in episodes), 10)
    info = next(e for e in episodes if e.episode_id == "free-1")
    assert info.instruction == USER and info.success_radius == 0.0
    assert not info.reference_path and math.isnan(info.goal.x)
    dataset_info = next(e for e in episodes if e.episode_id == first.group(1))
    assert (info.start.position.x, info.start.position.y) == \
        (dataset_info.start.position.x, dataset_info.start.position.y)
    assert spin_until(ros_node, lambda: "free episode free-1 ended" in sim_log(), 10), sim_log()
    lines = free_lines(sim_log())
    ended = next(line for line in lines if "free episode free-1 ended" in line)
    assert USER in ended and "decision" in ended and "path " in ended and "collision" in ended
    assert re.search(r"(stopped|ended) at \([-0-9.]+, [-0-9.]+, [-0-9.]+\)", ended), ended
    assert not any("SR" in line for line in lines), lines
    assert f"episode {first.group(1)} is not run, and not scored" in sim_log(), sim_log()
    assert f"episode {first.group(1)} ended" not in sim_log(), sim_log()

    # 2. As evaluate and dagger do: /start_episode, then that episode's own instruction. Scored.
    assert spin_until(ros_node, start_client.service_is_ready, 30)
    future = start_client.call_async(StartEpisode.Request(episode_id="", split=""))
    assert spin_until(ros_node, future.done, 60) and future.result().success, sim_log()
    scored = future.result().episode
    assert spin_until(ros_node, lambda: instruction_pub.get_subscription_count() >= 2, 30)
    instruction_pub.publish(String(data=scored.instruction))
    assert spin_until(ros_node, lambda: any(r.episode_id == scored.episode_id for r in results),
                      120), logs()
    result = next(r for r in results if r.episode_id == scored.episode_id)
    assert result.end_reason in ("stop", "max_steps") and math.isfinite(result.navigation_error)
    assert f"instruction received: episode {scored.episode_id}'s own" in sim_log(), sim_log()
    assert "free-2" not in sim_log(), sim_log()

    # 3. The user again, after that episode ended: a free episode from where the agent stands
    # (the simulator publishes its panorama anew, the navigator decides on it).
    instruct = processes.ros2_run("instruct_2", "difnav_policy", "instruct", "go back to the door")
    assert spin_until(ros_node, lambda: any(r.episode_id == "free-2" for r in results), 120), logs()
    assert instruct.wait(30) == 0, processes.log("instruct_2")
    assert next(r for r in results if r.episode_id == "free-2").steps >= 1, logs()
    assert f"after episode {scored.episode_id} ended" in sim_log(), sim_log()
