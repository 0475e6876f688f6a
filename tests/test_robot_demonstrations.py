"""Robot bags of the expert driving the robot-mode simulator through waypoint_follower, with
standard topics only, read back as training data (issue: fine-tuning from a robot's bags)."""

from difnav_policy.cli.robot_demonstrations import main


def test_the_expert_drives_the_robot_and_its_bag_is_training_data(tiny_dataset, tmp_path, capsys):
    from rosbags.highlevel import AnyReader

    from difnav_policy.data.robot_bags import is_robot_bag, read_robot_bag

    out = tmp_path / "robot_bags"
    assert main(["--dataset", str(tiny_dataset), "--split", "train", "--episodes", "1",
                 "--out", str(out)]) == 0
    bags = sorted(out.glob("episode_*"))
    assert len(bags) == 1 and is_robot_bag(bags[0]) and (bags[0] / "rig.yaml").exists()
    with AnyReader([bags[0]]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert not any(t.startswith("difnav_msgs") for t in types.values()), types
    assert types["/odom"] == "nav_msgs/msg/Odometry" and types["/instruction"] == "std_msgs/msg/String"
    assert types["/camera_front/color/image_raw"] == "sensor_msgs/msg/Image"
    record = read_robot_bag(bags[0])
    assert len(record.decisions) >= 2 and record.instruction
    assert record.decisions[-1].expert_stop and not record.decisions[0].expert_stop
    distances = [d.expert_geodesic_distance for d in record.decisions]
    assert distances == sorted(distances, reverse=True) and distances[-1] == 0.0
    assert "1 robot bags" in capsys.readouterr().out
    # a second run keeps the complete bag
    assert main(["--dataset", str(tiny_dataset), "--split", "train", "--episodes", "1",
                 "--out", str(out)]) == 0
