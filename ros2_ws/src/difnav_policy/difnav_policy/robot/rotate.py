"""Rotate-in-place capture: a panorama from one forward camera, for a robot that has no rig.

Before each decision the robot turns once on the spot while its camera streams; each view of the
panorama is then taken from the frame whose camera looked closest to that view's heading, by
odometry yaw, and reprojected through the camera's intrinsics at the yaw it had (so the few
degrees between a frame and its view are corrected, not ignored). The panorama is referred to
the robot's heading at the end of the turn, which is where it started.

When to turn (plain Python; panorama_assembler's mode `rotate` feeds it and publishes cmd_vel):
after an instruction, and after each waypoint once the robot has arrived (within `tolerance` of
it, or `stall_time` after it was sent) and stood still for `settle_time`. After a stop nothing is
captured until the next instruction. The turn is commanded at `angular_velocity` until the
odometry yaw has covered a full turn plus one view's worth of margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

IDLE, WAITING, TURNING = "idle", "waiting", "turning"


def wrap(angle: float) -> float:
    """angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class RotateConfig:
    """Args:
        num_views: Views of the panorama (headings i * 2 pi / num_views). Default 12.
        angular_velocity: Turning speed [rad/s], counter-clockwise. Default 1.0.
        tolerance: A waypoint counts as reached this close [m] (the navigator's). Default 0.25.
        stall_time: Seconds after a waypoint after which the robot counts as arrived wherever it
            is, once still. Default 3.
        settle_time: Seconds the robot must stand still before it turns. Default 0.5.
        still_distance: Motion below this [m] over settle_time counts as still. Default 0.01.
        still_angle: Turning below this [rad] over settle_time counts as still. Default 0.02.
    """

    num_views: int = 12
    angular_velocity: float = 1.0
    tolerance: float = 0.25
    stall_time: float = 3.0
    settle_time: float = 0.5
    still_distance: float = 0.01
    still_angle: float = 0.02

    def __post_init__(self):
        if self.num_views < 1:
            raise ValueError(f"num_views must be >= 1, got {self.num_views}")
        for name in ("angular_velocity", "tolerance", "stall_time", "settle_time",
                     "still_distance", "still_angle"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"rotate {name} must be a positive number, got {value!r}")

    @property
    def turn(self) -> float:
        """How far a capture turns [rad]: a full turn and one view's margin."""
        return 2.0 * math.pi * (1.0 + 1.0 / self.num_views)


class RotateCapture:
    def __init__(self, config: RotateConfig | None = None):
        self.config = config or RotateConfig()
        self.state = IDLE
        self.goal = None
        self.frames: list = []
        self.still_since = None
        self.last_pose = None
        self.captures = 0
        self.turn_time = math.nan

    # --- what the navigator does ------------------------------------------------------------
    def instruction(self, t: float) -> None:
        """A new instruction: capture as soon as the robot is still."""
        self.state, self.goal, self.goal_time = WAITING, None, t
        self.frames = []

    def waypoint(self, xy, t: float) -> None:
        """A waypoint was sent: capture once the robot has arrived and is still."""
        self.state, self.goal, self.goal_time = WAITING, (float(xy[0]), float(xy[1])), t
        self.frames = []

    def stopped(self) -> None:
        """The navigator stopped: no capture until the next instruction."""
        self.state, self.goal = IDLE, None
        self.frames = []

    # --- the robot --------------------------------------------------------------------------
    def odometry(self, x: float, y: float, yaw: float, t: float) -> float | None:
        """A pose at time t. Returns the angular velocity to command now (0.0 once, at the end of
        a turn), or None when this capture commands nothing."""
        if not all(math.isfinite(v) for v in (x, y, yaw, t)):
            return None
        previous, self.last_pose = self.last_pose, (x, y, yaw, t)
        if self.state == TURNING:
            self.turned += abs(wrap(yaw - previous[2])) if previous else 0.0
            if self.turned >= self.config.turn:
                self.state = IDLE
                self.end_yaw, self.end_time = yaw, t
                self.turn_time = t - self.turn_start
                return 0.0
            return self.config.angular_velocity
        if self.state != WAITING:
            return None
        if self.still_since is None or t < self.still_since \
                or math.hypot(x - self.still_pose[0], y - self.still_pose[1]) > self.config.still_distance \
                or abs(wrap(yaw - self.still_pose[2])) > self.config.still_angle:
            self.still_since, self.still_pose = t, (x, y, yaw)  # moving (or the clock went back)
            return None
        arrived = (self.goal is None
                   or math.hypot(x - self.goal[0], y - self.goal[1]) <= self.config.tolerance
                   or t - self.goal_time >= self.config.stall_time)
        if arrived and t - self.still_since >= self.config.settle_time:
            self.state, self.turned, self.turn_start = TURNING, 0.0, t
            self.frames = []
            return self.config.angular_velocity
        return None

    def frame(self, item, yaw: float) -> None:
        """A camera frame taken while turning, with the odometry yaw at its stamp."""
        if self.state == TURNING and math.isfinite(yaw):
            self.frames.append((item, yaw))

    def take(self):
        """After a finished turn, once: [(frame, yaw of the camera relative to the end heading)]
        for each view in heading order (the frame that looked closest to it; repeats possible),
        else None."""
        if self.state != IDLE or not self.frames or not hasattr(self, "end_yaw"):
            return None
        frames, self.frames = self.frames, []
        self.captures += 1
        chosen = []
        for i in range(self.config.num_views):
            heading = 2.0 * math.pi * i / self.config.num_views
            item, yaw = min(frames, key=lambda f: abs(wrap(f[1] - self.end_yaw - heading)))
            chosen.append((item, wrap(yaw - self.end_yaw)))
        del self.end_yaw
        return chosen
