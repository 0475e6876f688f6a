"""The README's quick start: simulator (auto start), navigator, then `instruct`, as three
separate `ros2 run` processes; the navigator must act on the simulator's first panorama."""

from conftest import spin_until


def test_simulator_navigator_and_instruct(processes, ros_node, tiny_dataset, tiny_checkpoint):
    from difnav_msgs.msg import EpisodeResult
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    samples, results = [], []
    ros_node.create_subscription(PoseArray, "candidate_waypoints", samples.append, reliable)
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"dataset:={tiny_dataset}", "-p", "width:=32", "-p", "height:=32",
                       "-p", "max_steps:=3")
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}")
    assert spin_until(ros_node, lambda: " in open_area_000" in processes.log("simulator")
                      and "loaded checkpoint" in processes.log("navigator"), 120), \
        processes.log("simulator") + processes.log("navigator")
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    assert spin_until(ros_node, lambda: bool(results), 120), (
        processes.log("simulator") + processes.log("navigator") + processes.log("instruct"))
    assert samples, "the navigator published no diffusion samples"
    assert instruct.wait(30) == 0
    assert results[0].steps >= 1 and results[0].end_reason in ("stop", "max_steps")
