"""The simulator node on a user's mesh (scene parameter): builds its episodes once, serves them."""

import numpy as np
import trimesh
from conftest import spin_until

Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def two_rooms_obj(path):
    """Two rooms in an L ([0,8]x[0,4] and [4,8]x[4,10], z-up) with a doorway, written y-up."""
    def box(lo, hi):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return trimesh.creation.box(extents=hi - lo,
                                    transform=trimesh.transformations.translation_matrix((lo + hi) / 2))

    h, t = 2.5, 0.1
    mesh = trimesh.util.concatenate([
        box((0, 0, -t), (8, 4, 0)), box((4, 4, -t), (8, 10, 0)),
        box((0, 0, h), (8, 4, h + t)), box((4, 4, h), (8, 10, h + t)),
        box((-t, 0, 0), (0, 4, h)), box((0, -t, 0), (8, 0, h)), box((8, 0, 0), (8 + t, 10, h)),
        box((0, 4, 0), (4, 4 + t, h)), box((4 - t, 4, 0), (4, 10, h)), box((4, 10, 0), (8, 10 + t, h)),
        box((4, 4, 0), (5.4, 4 + t, h)), box((6.6, 4, 0), (8, 4 + t, h))])
    mesh.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    mesh.export(str(path))
    return path


def test_simulator_serves_episodes_on_a_mesh(processes, ros_node, tmp_path):
    from difnav_msgs.msg import Panorama
    from difnav_msgs.srv import StartEpisode
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    mesh = two_rooms_obj(tmp_path / "two_rooms.obj")
    data_dir = tmp_path / "data"
    simulator = processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"scene:={mesh}", "-p", "up_axis:=y", "-p", "scene_episodes:=4",
                       "-p", "width:=32", "-p", "height:=32", "-p", "auto_start:=false",
                       env={"DIFNAV_DATA_DIR": str(data_dir)})
    panoramas = []
    ros_node.create_subscription(Panorama, "panorama", panoramas.append,
                                 QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    client = ros_node.create_client(StartEpisode, "start_episode")
    assert spin_until(ros_node, lambda: client.service_is_ready() or simulator.poll() is not None, 90)
    assert client.service_is_ready(), processes.log("simulator")
    future = client.call_async(StartEpisode.Request())
    assert spin_until(ros_node, future.done, 60), processes.log("simulator")
    response = future.result()
    assert response.success, response.message + processes.log("simulator")
    info = response.episode
    assert info.split == "scene" and info.scene_id == "two_rooms"
    assert "meter" in info.instruction and len(info.reference_path) >= 2
    assert 3.0 <= info.geodesic_distance <= 14.0 and abs(info.start.position.z) < 0.05

    assert spin_until(ros_node, lambda: panoramas, 60), processes.log("simulator")
    pano = panoramas[0]
    assert len(pano.rgb) == 12 and (pano.rgb[0].width, pano.rgb[0].height) == (32, 32)
    depth = np.frombuffer(bytes(pano.depth[0].data), np.float32)
    # inside the rooms every view hits a wall within the depth range
    assert np.all(np.isfinite(depth)) and depth.min() > 0.0

    cached = list((data_dir / "scenes_cache").glob("two_rooms-*/dataset.json"))
    assert len(cached) == 1, list((data_dir / "scenes_cache").iterdir())
