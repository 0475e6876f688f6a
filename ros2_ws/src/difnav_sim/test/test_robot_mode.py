"""Robot mode's core (difnav_sim.robot_mode, rendering.cameras): unicycle physics through the
lock-step collision model, simulated time, the camera rig, pacing and the episode's scoring."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from difnav_sim.navigation.motion import MotionModel
from difnav_sim.navigation.navigability import NavigableFloor
from difnav_sim.rendering.cameras import CameraSpec, RigRenderer
from difnav_sim.robot_mode import NS, Pacer, RobotConfig, RobotSim
from difnav_sim.tasks.dataset import make_dataset
from difnav_sim.tasks.env import VLNCEEnv
from mesh_helpers import room_mesh

FOUR = [("front", 0.0), ("left", 90.0), ("back", 180.0), ("right", 270.0)]


def four_cameras(width=40, height=30, hfov_deg=90.0):
    return [CameraSpec(name, width=width, height=height, hfov=math.radians(hfov_deg),
                       yaw=math.radians(yaw)) for name, yaw in FOUR]


class RoomEnv:
    """The part of VLNCEEnv that RobotSim uses, on a 10 x 10 m room (walls at x, y = 0.1, 9.9)."""

    mesh = room_mesh(10.0, 10.0)
    floor = NavigableFloor.from_mesh(mesh)

    def __init__(self, pose):
        self.motion = MotionModel(self.floor)
        self.scene = SimpleNamespace(mesh=self.mesh)
        self.pose, self.done, self.max_steps, self.steps = tuple(pose), False, 75, 0
        self.collisions = self.contacts = 0
        self.trajectory = [tuple(pose[:3])]

    def move(self, pose, record=False, contacts=0, collision=False):
        self.pose = tuple(pose)
        if not self.done:
            self.trajectory += [tuple(pose[:3])] if record else []
            self.contacts += contacts
            self.collisions += int(collision)

    def count_decision(self):
        self.steps += 1
        self.done = self.done or self.steps >= self.max_steps
        return self.done


def robot(pose, cameras=None, **config):
    env = RoomEnv(pose)
    sim = RobotSim(env, cameras or four_cameras(8, 6), RobotConfig(**config))
    sim.episode_started()
    return env, sim


def drive(sim, v, w, seconds):
    """Command (v, w), repeated every 0.2 s (as a controller would), for `seconds`."""
    ticks = int(round(seconds / sim.config.physics_step))
    out = []
    for i in range(ticks):
        if i % 10 == 0:
            assert sim.command(v, w)
        out.append(sim.tick())
    return out


def test_an_arc_and_a_line_in_open_space_follow_the_unicycle():
    x0, y0, yaw0 = 3.0, 3.0, 0.3
    env, sim = robot((x0, y0, 0.0, yaw0))
    v, w, t = 0.5, 0.4, 4.0
    ticks = drive(sim, v, w, t)
    x, y, z, yaw = sim.pose
    assert x == pytest.approx(x0 + v / w * (math.sin(yaw0 + w * t) - math.sin(yaw0)), abs=1e-6)
    assert y == pytest.approx(y0 - v / w * (math.cos(yaw0 + w * t) - math.cos(yaw0)), abs=1e-6)
    assert yaw == pytest.approx(yaw0 + w * t, abs=1e-9) and z == 0.0
    assert not any(tick.collided for tick in ticks) and env.collisions == 0
    odometry = ticks[-1].odometry
    assert odometry.linear[0] == pytest.approx(v, rel=1e-3) and abs(odometry.linear[1]) < 0.02
    assert odometry.angular == pytest.approx(w)
    # straight: v t along the heading; a reverse command backs up the same way
    env, sim = robot((3.0, 3.0, 0.0, math.pi / 4))
    drive(sim, 0.6, 0.0, 2.0)
    assert sim.pose[:2] == pytest.approx((3.0 + 1.2 * math.sqrt(0.5), 3.0 + 1.2 * math.sqrt(0.5)), abs=1e-6)
    drive(sim, -0.6, 0.0, 2.0)
    assert sim.pose[:2] == pytest.approx((3.0, 3.0), abs=1e-6)
    assert sim.pose[3] == pytest.approx(math.pi / 4)


def test_driving_into_a_wall_is_blocked_and_counted_as_one_collision_like_lock_step():
    start = (8.5, 5.0, 0.0, 0.0)
    env, sim = robot(start)
    ticks = drive(sim, 0.5, 0.0, 4.0)  # 2 m toward the wall at x = 9.9
    lock_step = MotionModel(RoomEnv.floor).step(start, (10.5, 5.0, 0.0))
    assert lock_step.collided
    # stopped where lock-step's walk stops, up to one of its 0.05 m substeps (robot mode moves
    # 1 cm a tick, so it gets to the edge of the last free cell)
    assert sim.pose[0] == pytest.approx(lock_step.pose[0], abs=RoomEnv.floor.cell_size + 1e-6)
    assert sim.pose[0] < 9.9
    assert sim.pose[1] == pytest.approx(5.0, abs=1e-6)  # head-on: no slide
    touching = [t for t in ticks if t.collided]
    assert len(touching) > 20 and env.contacts == len(touching)
    assert env.collisions == 1 and sum(t.new_collision for t in ticks) == 1
    assert ticks[-1].odometry.linear[0] == pytest.approx(0.0, abs=1e-9)  # blocked: no motion
    # backing off and driving in again, later than collision_gap: a second collision
    drive(sim, -0.5, 0.0, 1.0)
    drive(sim, 0.5, 0.0, 2.0)
    assert env.collisions == 2
    # at an angle, the robot slides along the wall (as lock-step's walk does), still one touch
    start = (8.5, 3.0, 0.0, math.radians(30))
    env, sim = robot(start)
    drive(sim, 0.5, 0.0, 6.0)  # 3 m commanded
    target = (8.5 + 3.0 * math.cos(start[3]), 3.0 + 3.0 * math.sin(start[3]), 0.0)
    lock_step = MotionModel(RoomEnv.floor).step(start, target)
    assert lock_step.collided and sim.pose[0] < 9.9
    assert sim.pose[:2] == pytest.approx(lock_step.pose[:2], abs=2 * RoomEnv.floor.cell_size)
    assert sim.pose[1] > 3.0 + 1.5 * math.tan(start[3]) + 0.3  # slid on past the contact point
    assert env.collisions == 1


def test_stale_and_non_finite_commands():
    env, sim = robot((5.0, 5.0, 0.0, 0.0))
    assert sim.velocity() == (0.0, 0.0)  # no command yet
    assert sim.command(0.5, 0.1)
    for _ in range(25):  # 0.5 s: the command still holds
        sim.tick()
    assert sim.velocity() == (0.5, 0.1)
    sim.tick()  # 0.52 s after it: stale
    assert sim.velocity() == (0.0, 0.0)
    x = sim.pose[0]
    sim.tick()
    assert sim.pose[0] == x
    assert sim.command(0.4, 0.0)
    for bad in ((math.nan, 0.0), (0.0, math.inf), (-math.inf, 0.0), ("x", 0.0)):
        assert not sim.command(*bad)
    assert sim.velocity() == (0.4, 0.0)  # the last valid command stands
    assert sim.command(5.0, -9.0)  # clipped to the base's limits
    assert sim.velocity() == (1.0, -2.0)


def test_simulated_time_odometry_and_camera_ticks():
    env, sim = robot((5.0, 5.0, 0.0, 0.0), cameras=four_cameras(40, 30))
    ticks = [sim.tick() for _ in range(20)]
    assert [t.time_ns for t in ticks] == [(i + 1) * 20_000_000 for i in range(20)]
    assert sim.time == pytest.approx(0.4) and sim.time_ns == 400_000_000
    assert all(t.odometry is not None for t in ticks)  # 50 Hz = every tick
    camera_ticks = [i for i, t in enumerate(ticks) if t.frames is not None]
    assert camera_ticks == [4, 9, 14, 19]  # 10 Hz = every 5th tick
    frames = ticks[4].frames
    assert [f.camera.name for f in frames] == ["front", "left", "back", "right"]
    for frame in frames:
        assert frame.rgb.shape == (30, 40, 3) and frame.rgb.dtype == np.uint8
        assert frame.depth.shape == (30, 40) and frame.depth.dtype == np.float32
        assert np.all(frame.depth > 0) and np.all(frame.depth <= 10.0)
    # looking at the wall at x = 9.9 from x = 5: the centre of the front view is 4.9 m away
    front = frames[0].depth
    assert front[14:16, 19:21] == pytest.approx(4.9, abs=0.02)
    assert frames[2].depth[14:16, 19:21] == pytest.approx(4.9, abs=0.02)  # back: x = 0.1
    config = RobotConfig(physics_step=0.03, odom_rate=50.0, camera_rate=10.0)
    assert (config.odom_every, config.camera_every) == (1, 3)  # rounded to whole ticks
    with pytest.raises(ValueError):
        RobotConfig(physics_step=0.0)
    with pytest.raises(ValueError):
        RobotConfig(camera_rate=math.nan)


def test_rigs_render_at_their_size_and_the_fast_path_matches_per_pixel_rays():
    mesh = RoomEnv.mesh
    pose = (3.0, 4.0, 0.0, 0.4)
    fast = RigRenderer(mesh, four_cameras(48, 36))
    exact = RigRenderer(mesh, four_cameras(48, 36), method="per_view")
    assert (fast.method, exact.method) == ("panorama", "per_view")
    for a, b in zip(fast.render(pose), exact.render(pose)):
        assert a.depth.shape == b.depth.shape == (36, 48)
        close = np.abs(a.depth - b.depth) < 1e-3
        assert close.mean() > 0.97
        assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max(axis=-1)[close].mean() < 2.0
    # a rotate rig (one forward camera), cameras off the axis and tilted, an equirect camera
    rotate = RigRenderer(mesh, [CameraSpec("front", width=64, height=64)])
    assert rotate.method == "panorama" and rotate.render(pose)[0].rgb.shape == (64, 64, 3)
    odd = [CameraSpec("a", width=20, height=10, x=0.2, y=0.1, yaw=0.3, pitch=0.2),
           CameraSpec("b", width=30, height=20, hfov=1.2, yaw=2.0, z=-0.5)]
    frames = RigRenderer(mesh, odd).render(pose)
    assert [f.rgb.shape for f in frames] == [(10, 20, 3), (20, 30, 3)]
    equirect = RigRenderer(mesh, [CameraSpec("equirect", model="equirect", width=64, height=32)])
    frame = equirect.render((5.0, 5.0, 0.0, 0.0))[0]
    assert frame.rgb.shape == (32, 64, 3) and frame.depth.shape == (32, 64)
    # ranges along the horizon: centre column forward (+x wall, 4.9 m), column W/4 to the right
    horizon = frame.depth[15:17].mean(axis=0)
    assert horizon[31:33].mean() == pytest.approx(4.9, abs=0.1)
    assert horizon[15:17].mean() == pytest.approx(4.9, abs=0.1)
    rays = CameraSpec("e", model="equirect", width=64, height=32).body_rays()
    assert rays[16, 16, 1] > 0.99 and rays[16, 48, 1] < -0.99  # W/4 looks left, 3W/4 right
    with pytest.raises(ValueError):
        CameraSpec("bad", hfov=math.pi)
    with pytest.raises(ValueError):
        RigRenderer(mesh, [CameraSpec("a"), CameraSpec("a")])


def test_the_pacer_bounds_simulated_time_by_the_real_time_factor():
    pacer = Pacer(0.02, real_time_factor=1.0)
    assert pacer.due(100.0, 0.0) == 0
    assert pacer.due(100.05, 0.0) == 2
    assert pacer.due(100.05, 0.04) == 0
    assert pacer.due(100.2, 0.04) == 1  # 0.16 s behind: the lag is dropped, no burst
    assert pacer.dropped > 0.1
    assert pacer.due(100.22, 0.06) == 1
    half = Pacer(0.02, real_time_factor=0.5)
    assert half.due(0.0, 0.0) == 0 and half.due(0.08, 0.0) == 2
    assert Pacer(0.02, real_time_factor=0.0).due(0.0, 123.0) == 5  # unlimited: a burst per call


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot_data")
    make_dataset(out, categories=["open_area"], scenes_per_category=1, episodes_per_scene=2, seed=2,
                 min_distance=4.0, max_distance=12.0, progress=False)
    return out


def test_an_episode_is_scored_from_the_driven_path(dataset_dir):
    env = VLNCEEnv(dataset_dir, split="train", width=8, height=8, num_views=1, max_steps=3)
    sim = RobotSim(env, four_cameras(16, 12), RobotConfig(max_episode_time=6.0))
    assert env.reset(observe=False) is None
    sim.episode_started()
    start = np.array(env.pose[:3])
    path = env.episode.reference_path
    heading = math.atan2(path[1][1] - path[0][1], path[1][0] - path[0][0])
    # face the reference path's first segment, then drive 1 m along it
    turn = math.remainder(heading - env.pose[3], 2 * math.pi)
    drive(sim, 0.0, math.copysign(1.0, turn), abs(turn))
    ticks = drive(sim, 0.5, 0.0, 2.0)
    walked = sum(math.hypot(*t.odometry.linear) * 0.02 for t in ticks)
    assert walked > 0.5
    assert env.steps == 0 and len(env.trajectory) >= 4  # a point every 0.25 m
    assert np.all(np.linalg.norm(np.diff(env.trajectory, axis=0), axis=1) < 0.26)
    assert not sim.count_decision() and not sim.count_decision() and env.steps == 2
    assert sim.count_decision() and env.done  # the third decision is max_steps
    result = env.result("max_steps")
    assert result.steps == 3 and result.end_reason == "max_steps"
    assert np.allclose(result.trajectory[-1], sim.pose[:3]) and np.allclose(result.trajectory[0], start)
    assert result.trajectory_length == pytest.approx(walked, abs=0.05)
    # after the end the robot still moves, but nothing more is recorded
    before = len(env.trajectory)
    drive(sim, 0.5, 0.0, 1.0)
    assert len(env.trajectory) == before and env.pose == sim.pose
    # a new episode: the time budget runs out after max_episode_time of simulated time
    env.reset(observe=False)
    sim.episode_started()
    out = drive(sim, 0.0, 0.0, 6.0)
    assert not any(t.timed_out for t in out[:-1]) and out[-1].timed_out
    sim.finish_trajectory()
    metrics = env.end("max_time")
    assert metrics.trajectory_length == 0.0 and len(metrics.trajectory) == 1 and metrics.steps == 0
    # a free episode starts where the robot stands; its budget starts then
    free = env.start_free("go somewhere", "free-1")
    sim.episode_started()
    assert np.allclose(free.start_position, sim.pose[:3]) and sim.episode_time == 0.0
    assert sim.time_budget() == 6.0
    assert RobotSim(env, four_cameras(4, 3)).time_budget() == 3 * 4.0  # max_steps x 4 s
    assert sim.time_ns % NS == sim.ticks * 20_000_000 % NS
