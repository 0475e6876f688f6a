"""The simulator's robot mode in plain Python (no rclpy): a differential-drive robot driven by
velocity commands, in simulated time, with the lock-step simulator's scenes, collision model,
episodes and scoring.

RobotSim owns a VLNCEEnv (its episodes, scene, navigable floor and scoring) and adds:

- Physics at a fixed step (physics_step, 20 ms by default) of simulated time: the last velocity
  command (v forward [m/s], w yaw rate [rad/s], clipped to the base's limits) is integrated as a
  unicycle over the step (the exact arc), and the step's displacement goes through the lock-step
  simulator's own collision model, navigation.motion.MotionModel (sliding along walls over the
  floor's clearance field, no passing through walls, z the floor under the robot). A command
  older than command_timeout (0.5 s of simulated time) or none at all means zero velocity;
  a command that is not finite is ignored (command() returns False).
- Simulated time: integer nanoseconds, physics_step per tick, so stamps never drift. Odometry
  every odom period (50 Hz: every tick), camera frames every camera period (10 Hz: every 5th
  tick), both stamped with the tick's time, all cameras of a frame at the same instant.
- Cameras: a rig (rendering.cameras.RigRenderer: pinhole RGB-D cameras or one equirectangular
  camera), rendered at the robot's pose, built once per scene.
- Scoring, as in the lock-step simulator (VLNCEEnv.result): the trajectory is the start, then a
  point each time the robot has moved trajectory_spacing (0.25 m, VLN-CE's forward step) from
  the last one, then the end position; path length, SR, SPL, nDTW... are computed from it as
  today. Decisions (`steps`) are the navigator's waypoint goals, counted by count_decision() (the
  node counts those it sees on /waypoint_goal; it does not execute them: the robot follows
  /cmd_vel), and the episode still ends after max_steps of them. A collision is a touch: a run of
  ticks whose motion was blocked or deflected by a wall (the lock-step model's contacts), runs
  less than collision_gap (0.5 s) apart counting once (lock-step counts the decisions that
  touched a wall; a decision's walk there lasts about a second). The episode also ends after
  max_episode_time of simulated time (0: max_steps x SECONDS_PER_DECISION = 4 s, 300 s for 75
  decisions): tick() reports timed_out.

Pacer paces simulated time against the wall clock: at most real_time_factor x real time (so the
nodes the simulator drives, which compute in real time, keep up), as fast as the machine allows
below that; a lag beyond max_lag is dropped rather than caught up in a burst (the simulation
then runs slower than asked, never in jumps). Everything the simulation does is a function of the
commands and the simulated time they arrive at, not of the machine's speed.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .rendering.cameras import CAMERA_HEIGHT, CameraFrame, CameraSpec, RigRenderer

NS = 1_000_000_000
SECONDS_PER_DECISION = 4.0  # time budget per decision of max_steps when max_episode_time is 0


def _ticks(period_s: float, step_ns: int) -> int:
    """Whole physics ticks in a period (at least one)."""
    return max(1, int(round(period_s * NS / step_ns)))


@dataclass(frozen=True)
class RobotConfig:
    physics_step: float = 0.02  # [s] of simulated time per tick
    odom_rate: float = 50.0  # [Hz] of simulated time (rounded to whole ticks)
    camera_rate: float = 10.0  # [Hz] of simulated time (rounded to whole ticks)
    command_timeout: float = 0.5  # [s]: an older command means zero velocity
    max_linear_velocity: float = 1.0  # [m/s] |v| limit of the base
    max_angular_velocity: float = 2.0  # [rad/s] |w| limit of the base
    camera_height: float = CAMERA_HEIGHT  # rig reference above the floor [m]
    max_depth: float = 10.0  # [m]
    trajectory_spacing: float = 0.25  # [m] between recorded trajectory points
    collision_gap: float = 0.5  # [s]: contacts closer than this are one collision
    max_episode_time: float = 0.0  # [s] of simulated time; 0: max_steps x SECONDS_PER_DECISION

    def __post_init__(self):
        positive = ("physics_step", "odom_rate", "camera_rate", "command_timeout",
                    "max_linear_velocity", "max_angular_velocity", "max_depth",
                    "trajectory_spacing")
        for name in positive:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        for name in ("camera_height", "collision_gap", "max_episode_time"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or (name != "camera_height" and value < 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        if self.physics_step > 0.1:
            raise ValueError(f"physics_step must be at most 0.1 s, got {self.physics_step}")

    @property
    def step_ns(self) -> int:
        return int(round(self.physics_step * NS))

    @property
    def odom_every(self) -> int:
        """Ticks between two odometry messages."""
        return _ticks(1.0 / self.odom_rate, self.step_ns)

    @property
    def camera_every(self) -> int:
        """Ticks between two camera frames."""
        return _ticks(1.0 / self.camera_rate, self.step_ns)


@dataclass(frozen=True)
class Odometry:
    pose: tuple  # (x, y, z_floor, yaw) in the odometry (world) frame
    linear: tuple  # (vx, vy) in base_link [m/s]: the motion actually made (sliding included)
    angular: float  # yaw rate [rad/s]


@dataclass
class Tick:
    time_ns: int
    odometry: Odometry | None = None  # on odometry ticks with a scene
    frames: list[CameraFrame] | None = None  # on camera ticks with a scene
    collided: bool = False  # the tick's motion touched a wall
    new_collision: bool = False  # ... and it counted as a collision
    timed_out: bool = False  # the running episode reached max_episode_time


class RobotSim:
    """A robot in the VLNCEEnv's current scene (see the module docstring).

    The caller starts episodes on the env (env.reset / env.start_free) and then calls
    episode_started(); it ends them with finish_trajectory() then env.end(reason)."""

    def __init__(self, env, cameras, config: RobotConfig | None = None, render_method: str = "auto"):
        self.env = env
        self.cameras = list(cameras)
        if not self.cameras:
            raise ValueError("the robot needs at least one camera")
        for camera in self.cameras:
            if not isinstance(camera, CameraSpec):
                raise ValueError(f"cameras must be CameraSpec, got {type(camera).__name__}")
        if len({c.name for c in self.cameras}) != len(self.cameras):
            raise ValueError(f"camera names must be unique, got {[c.name for c in self.cameras]}")
        self.config = config or RobotConfig()
        self.render_method = render_method
        self.ticks = 0
        self.time_ns = 0
        self._command = (0.0, 0.0)
        self._command_ns: int | None = None
        self._renderers: OrderedDict = OrderedDict()
        self._last_contact_ns: int | None = None
        self._recorded: np.ndarray | None = None
        self._episode_start_ns = 0
        self._pose: tuple | None = None
        self.render_seconds = 0.0  # wall time spent rendering (statistics)
        self.frames = 0

    # ------------------------------------------------------------------ time and commands
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.time_ns / NS

    def command(self, linear: float, angular: float) -> bool:
        """A velocity command (forward [m/s], yaw rate [rad/s]) from now on; False (and ignored)
        when either is not finite. Values beyond the base's limits are clipped."""
        try:
            v, w = float(linear), float(angular)
        except (TypeError, ValueError):
            return False
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        c = self.config
        self._command = (min(max(v, -c.max_linear_velocity), c.max_linear_velocity),
                         min(max(w, -c.max_angular_velocity), c.max_angular_velocity))
        self._command_ns = self.time_ns
        return True

    def velocity(self) -> tuple[float, float]:
        """The command in force: the last one, or zero when it is older than command_timeout."""
        if self._command_ns is None:
            return 0.0, 0.0
        if self.time_ns - self._command_ns > self.config.command_timeout * NS:
            return 0.0, 0.0
        return self._command

    @property
    def pose(self) -> tuple | None:
        return self._pose

    # ------------------------------------------------------------------ episodes
    def episode_started(self) -> None:
        """After env.reset() or env.start_free(): the robot stands at the env's pose, still
        (a command of the previous episode is dropped), the time budget starts now."""
        self._pose = tuple(float(v) for v in self.env.pose)
        self._command, self._command_ns = (0.0, 0.0), None
        self._recorded = np.array(self._pose[:3], dtype=np.float64)
        self._last_contact_ns = None
        self._episode_start_ns = self.time_ns

    @property
    def episode_time(self) -> float:
        """Simulated seconds since the episode started."""
        return (self.time_ns - self._episode_start_ns) / NS

    def time_budget(self) -> float:
        """The running episode's max_episode_time [s]."""
        if self.config.max_episode_time > 0:
            return self.config.max_episode_time
        return self.env.max_steps * SECONDS_PER_DECISION

    def count_decision(self) -> bool:
        """A decision of the navigator (a waypoint goal); True when it was the max_steps-th, which
        ended the episode (env.end("max_steps"), the trajectory completed first)."""
        if self.env.done:
            return False
        if self.env.steps + 1 >= self.env.max_steps:
            self.finish_trajectory()
        return self.env.count_decision()

    def finish_trajectory(self) -> None:
        """Before an episode ends: its last point is where the robot stands."""
        if self._pose is not None and not self.env.done:
            self.env.move(self._pose, record=self._moved_from_recorded() > 1e-6)

    def _moved_from_recorded(self) -> float:
        if self._recorded is None or self._pose is None:
            return 0.0
        return float(np.linalg.norm(np.asarray(self._pose[:3]) - self._recorded))

    # ------------------------------------------------------------------ simulation
    def tick(self) -> Tick:
        """Advance simulated time by one physics step; the robot moves, odometry and camera
        frames come out when due."""
        c = self.config
        self.ticks += 1
        self.time_ns = self.ticks * c.step_ns
        out = Tick(self.time_ns)
        motion = self.env.motion
        if self._pose is None or motion is None:
            return out
        dt = c.step_ns / NS
        v, w = self.velocity()
        x, y, z, yaw = self._pose
        turn = w * dt
        if abs(turn) > 1e-9:
            dx = v / w * (math.sin(yaw + turn) - math.sin(yaw))
            dy = -v / w * (math.cos(yaw + turn) - math.cos(yaw))
        else:
            dx, dy = v * dt * math.cos(yaw), v * dt * math.sin(yaw)
        new_yaw = math.remainder(yaw + turn, 2.0 * math.pi)
        nx, ny, nz = x, y, z
        contacts = 0
        if dx * dx + dy * dy > 1e-18:
            result = motion.step(self._pose, (x + dx, y + dy, z))
            nx, ny, nz = (float(v_) for v_ in result.pose[:3])
            contacts = int(result.contacts)
        self._pose = (nx, ny, nz, new_yaw)
        running = not self.env.done
        if contacts:
            out.collided = True
            last = self._last_contact_ns
            out.new_collision = running and (last is None or self.time_ns - last > c.collision_gap * NS)
            self._last_contact_ns = self.time_ns
        record = running and self._moved_from_recorded() >= c.trajectory_spacing
        self.env.move(self._pose, record=record, contacts=contacts if running else 0,
                      collision=out.new_collision)
        if record:
            self._recorded = np.array(self._pose[:3], dtype=np.float64)
        if self.ticks % c.odom_every == 0:
            mx, my = nx - x, ny - y
            cy, sy = math.cos(yaw), math.sin(yaw)
            out.odometry = Odometry(self._pose, ((cy * mx + sy * my) / dt, (-sy * mx + cy * my) / dt),
                                    w)
        if self.ticks % c.camera_every == 0:
            out.frames = self.render()
        if running and self.episode_time >= self.time_budget() - 1e-9:
            out.timed_out = True
        return out

    def odometry(self) -> Odometry | None:
        """Odometry at the current pose with the command in force as the twist (between ticks)."""
        if self._pose is None:
            return None
        v, w = self.velocity()
        return Odometry(self._pose, (v, 0.0), w)

    def renderer(self) -> RigRenderer | None:
        scene = self.env.scene
        if scene is None:
            return None
        key = id(scene)
        if key in self._renderers:
            self._renderers.move_to_end(key)
            return self._renderers[key][1]
        renderer = RigRenderer(scene.mesh, self.cameras, max_depth=self.config.max_depth,
                               camera_height=self.config.camera_height, method=self.render_method)
        self._renderers[key] = (scene, renderer)  # the scene is kept so its id stays unique
        while len(self._renderers) > 2:
            self._renderers.popitem(last=False)
        return renderer

    def render(self) -> list[CameraFrame] | None:
        """Every camera at the robot's current pose."""
        renderer = self.renderer()
        if renderer is None or self._pose is None:
            return None
        started = time.perf_counter()
        frames = renderer.render(self._pose)
        self.render_seconds += time.perf_counter() - started
        self.frames += 1
        return frames


class Pacer:
    """How many physics ticks may run now so that simulated time goes at most real_time_factor
    times as fast as the wall clock (real_time_factor <= 0: no limit, max_burst per call).
    A lag of more than max_lag simulated seconds (the machine is too slow) is dropped: the anchor
    moves, so the simulation runs slower rather than catching up in a burst."""

    def __init__(self, step: float, real_time_factor: float = 1.0, max_lag: float = 0.1,
                 max_burst: int = 5):
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"step must be > 0, got {step!r}")
        if not math.isfinite(real_time_factor):
            raise ValueError(f"real_time_factor must be finite, got {real_time_factor!r}")
        self.step, self.factor = float(step), float(real_time_factor)
        self.max_lag, self.max_burst = float(max_lag), int(max_burst)
        self._anchor: tuple[float, float] | None = None  # (wall, sim)
        self.dropped = 0.0  # simulated seconds of lag dropped so far

    def due(self, wall: float, sim: float) -> int:
        if self.factor <= 0:
            return self.max_burst
        if self._anchor is None:
            self._anchor = (wall, sim)
        target = self._anchor[1] + (wall - self._anchor[0]) * self.factor
        behind = target - sim
        if behind > self.max_lag:
            self.dropped += behind - self.step
            self._anchor = (wall, sim + self.step)
            behind = self.step
        return max(0, min(self.max_burst, int(math.floor(behind / self.step + 1e-9))))
