"""The waypoint follower's controller: a goal position (and optionally a heading) in the odometry
frame plus the robot's odometry pose -> a unicycle command (linear x, angular z), for robots
without Nav2. Plain Python: no rclpy, no difnav_sim; the `waypoint_follower` node
(difnav_policy.nodes.waypoint_follower_node) only translates messages to and from it.

The law (`target_velocity`), with d the distance to the goal, alpha the bearing of the goal in
the robot's frame and e the goal heading's error (all wrapped to [-pi, pi]):

- position reached (d <= goal_tolerance, latched per goal by WaypointFollower):
  turn in place to the goal's heading (w = heading_gain * e) while |e| > yaw_tolerance and the
  goal has a heading and align_heading is set; then (0, 0): the goal is reached.
- |alpha| > rotate_in_place_angle (the goal is behind or aside): v = 0, w = heading_gain * alpha.
- otherwise: v = min(max_linear_velocity, linear_gain * d, sqrt(2 max_linear_acceleration d))
  * cos(alpha), w = heading_gain * alpha.

Every |w| is also capped by max_angular_velocity and sqrt(2 max_angular_acceleration |error|),
and v by sqrt(2 max_linear_acceleration d): from these speeds the ramp below can still stop at
the goal (or the heading) without overshooting it. The unicycle never reverses (v >= 0).
`ramp` then moves the previous command toward that target by at most max_*_acceleration * dt
per step, and clamps it to the velocity limits: the command never exceeds a limit.
WaypointFollower.step adds the safety stops, which are immediate zeros (no ramp): no goal, a
stop decision, a goal older than goal_timeout, odometry older than odom_timeout (or none),
malformed (non-finite) input, and a clock that went backwards (the state is reset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

# Modes of a command (Command.mode): why it is what it is.
IDLE = "idle"                      # no goal (none yet, or cleared by a stop or malformed input)
NO_ODOMETRY = "no_odometry"        # a goal, but no valid odometry received yet
STALE_ODOMETRY = "stale_odometry"  # the last odometry is older than odom_timeout
GOAL_TIMEOUT = "goal_timeout"      # the goal is older than goal_timeout: goals stopped coming
CLOCK_RESET = "clock_reset"        # the clock went backwards: state reset
ROTATING = "rotating"              # turning in place toward a goal behind or aside
DRIVING = "driving"                # driving toward the goal
ALIGNING = "aligning"              # at the goal position, turning to the goal's heading
REACHED = "reached"                # goal reached: ramping down to zero and holding zero
MOVING = (ROTATING, DRIVING, ALIGNING)


@dataclass(frozen=True)
class FollowerConfig:
    """Limits and gains of the controller (SI units; defaults in brackets)."""

    max_linear_velocity: float = 0.5
    """[0.5 m/s] the largest forward speed commanded; the unicycle never reverses."""
    max_angular_velocity: float = 1.0
    """[1.0 rad/s] the largest |angular z| commanded."""
    max_linear_acceleration: float = 0.5
    """[0.5 m/s^2] the largest change of the linear command per second, speeding up and slowing
    down alike (the safety stops excepted: they are immediate zeros)."""
    max_angular_acceleration: float = 2.0
    """[2.0 rad/s^2] the largest change of the angular command per second (same exception)."""
    goal_tolerance: float = 0.25
    """[0.25 m] the goal position counts as reached within this distance (Nav2's
    SimpleGoalChecker xy_goal_tolerance); once reached it stays reached for that goal."""
    yaw_tolerance: float = 0.25
    """[0.25 rad] the goal heading counts as reached within this error (Nav2's
    yaw_goal_tolerance); used only with align_heading."""
    align_heading: bool = True
    """[true] at the goal position, turn in place to the goal's orientation before the goal
    counts as reached (a goal at the robot's own position with a heading is a turn in place,
    as the navigator publishes them); false: the orientation is ignored."""
    linear_gain: float = 1.0
    """[1.0 1/s] the forward speed target near the goal is linear_gain * distance (slows down
    on the approach; max_linear_velocity caps it far away)."""
    heading_gain: float = 2.0
    """[2.0 1/s] the angular speed target is heading_gain * heading error."""
    rotate_in_place_angle: float = 0.785
    """[0.785 rad, 45 degrees] a goal whose bearing is further off than this (behind or aside) is
    turned to in place (v = 0) before driving; below it the robot drives and steers at once,
    its speed scaled by cos(bearing)."""
    goal_timeout: float = 10.0
    """[10.0 s] a goal not reached and received longer ago than this, with no newer one, is
    given up: zero command (goals stopped coming: the navigator died or hung). The navigator
    publishes one goal per decision and waits for the robot to get there, so this must exceed
    the time a waypoint takes to reach, turns included; 0 disables the timeout."""
    odom_timeout: float = 0.5
    """[0.5 s] odometry received longer ago than this is stale: zero command until a new one
    (0.5 s at 0.5 m/s is 0.25 m driven blind, the goal tolerance)."""

    def __post_init__(self):
        for field in fields(self):
            value = getattr(self, field.name)
            if field.type in ("bool", bool):
                if not isinstance(value, bool):
                    raise ValueError(f"{field.name} must be true or false, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"{field.name} must be a finite number, got {value!r}")
            if field.name == "goal_timeout":
                if value < 0:
                    raise ValueError(f"goal_timeout must be >= 0 (0 disables it), got {value}")
            elif field.name == "rotate_in_place_angle":
                if not 0 < value <= math.pi:
                    raise ValueError(f"rotate_in_place_angle must be in (0, pi], got {value}")
            elif not value > 0:
                raise ValueError(f"{field.name} must be > 0, got {value}")


@dataclass(frozen=True)
class Pose2D:
    """The robot's pose in the odometry frame: x, y [m], yaw [rad]."""

    x: float
    y: float
    yaw: float

    def __post_init__(self):
        if not all(math.isfinite(v) for v in (self.x, self.y, self.yaw)):
            raise ValueError(f"pose is not finite: ({self.x}, {self.y}, {self.yaw})")


@dataclass(frozen=True)
class Goal:
    """A goal in the odometry frame: x, y [m]; yaw [rad] or None (no heading to reach)."""

    x: float
    y: float
    yaw: float | None = None

    def __post_init__(self):
        values = (self.x, self.y) + (() if self.yaw is None else (self.yaw,))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"goal is not finite: ({self.x}, {self.y}, {self.yaw})")


@dataclass(frozen=True)
class Command:
    """linear x [m/s] and angular z [rad/s] of a unicycle, and why (one of the modes above)."""

    linear: float = 0.0
    angular: float = 0.0
    mode: str = IDLE

    @property
    def is_zero(self) -> bool:
        return self.linear == 0.0 and self.angular == 0.0


def wrap_angle(angle: float) -> float:
    """angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float | None:
    """Yaw about +z of a quaternion; None for the all-zero quaternion (no orientation given).
    ValueError when not finite."""
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        raise ValueError(f"orientation is not finite: ({x}, {y}, {z}, {w})")
    if x == 0.0 and y == 0.0 and z == 0.0 and w == 0.0:
        return None
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _turn(config: FollowerConfig, error: float) -> float:
    """The angular speed target for a heading error: proportional, capped by the velocity limit
    and by the speed from which the acceleration limit still stops at zero error."""
    speed = min(config.heading_gain * abs(error), config.max_angular_velocity,
                math.sqrt(2.0 * config.max_angular_acceleration * abs(error)))
    return math.copysign(speed, error) if error else 0.0


def target_velocity(config: FollowerConfig, pose: Pose2D, goal: Goal,
                    position_reached: bool = False) -> Command:
    """The command the law asks for, before the acceleration ramp (see the module docstring).
    position_reached: the goal position was reached before (a latch kept by WaypointFollower),
    so a drift back out of tolerance while aligning does not restart the approach."""
    dx, dy = goal.x - pose.x, goal.y - pose.y
    distance = math.hypot(dx, dy)
    if position_reached or distance <= config.goal_tolerance:
        if config.align_heading and goal.yaw is not None:
            error = wrap_angle(goal.yaw - pose.yaw)
            if abs(error) > config.yaw_tolerance:
                return Command(0.0, _turn(config, error), ALIGNING)
        return Command(0.0, 0.0, REACHED)
    bearing = wrap_angle(math.atan2(dy, dx) - pose.yaw)
    if abs(bearing) > config.rotate_in_place_angle:
        return Command(0.0, _turn(config, bearing), ROTATING)
    speed = min(config.max_linear_velocity, config.linear_gain * distance,
                math.sqrt(2.0 * config.max_linear_acceleration * distance))
    return Command(speed * math.cos(bearing), _turn(config, bearing), DRIVING)


def ramp(target: float, current: float, max_acceleration: float, max_velocity: float,
         dt: float) -> float:
    """target, reached from current by a step of at most max_acceleration * dt, within
    [-max_velocity, max_velocity]."""
    step = max_acceleration * max(dt, 0.0)
    value = min(max(target, current - step), current + step)
    return min(max(value, -max_velocity), max_velocity)


def control(config: FollowerConfig, pose: Pose2D, goal: Goal, velocity: tuple[float, float],
            dt: float, position_reached: bool = False) -> Command:
    """One control step, a pure function: the law's target for pose and goal, ramped from
    velocity (linear, angular: the previous command, open loop as Nav2's velocity smoother by
    default) over dt [s] within the acceleration and velocity limits."""
    target = target_velocity(config, pose, goal, position_reached)
    linear = ramp(target.linear, velocity[0], config.max_linear_acceleration,
                  config.max_linear_velocity, dt)
    angular = ramp(target.angular, velocity[1], config.max_angular_acceleration,
                   config.max_angular_velocity, dt)
    return Command(max(linear, 0.0), angular, target.mode)


class WaypointFollower:
    """The controller's state between steps: the goal and the odometry with the times they were
    received, the previous command and the per-goal latches. Times are seconds of one clock
    (the node's: sim time under use_sim_time); a time earlier than one already seen means the
    clock went backwards: everything is reset (goal, odometry, command), and the next step says
    so (mode CLOCK_RESET)."""

    def __init__(self, config: FollowerConfig | None = None):
        self.config = config or FollowerConfig()
        self.goal: Goal | None = None
        self.goal_time: float | None = None
        self.pose: Pose2D | None = None
        self.pose_time: float | None = None
        self.velocity = (0.0, 0.0)
        self.position_reached = False
        self.reached = False
        self.latest_time: float | None = None
        self.clock_reset = False

    def _observe(self, now: float) -> None:
        if self.latest_time is not None and now < self.latest_time:
            self.reset()
            self.clock_reset = True
        self.latest_time = now

    def reset(self) -> None:
        """Forget the goal, the odometry and the previous command."""
        self.clear_goal()
        self.pose = self.pose_time = None
        self.latest_time = None

    def set_goal(self, goal: Goal, now: float) -> None:
        """A new goal (replaces the current one; an equal one only refreshes its time, so a
        publisher that repeats its goal keeps it alive without restarting the approach)."""
        self._observe(now)
        if goal != self.goal:
            self.position_reached = self.reached = False
        self.goal, self.goal_time = goal, now

    def clear_goal(self) -> None:
        """No goal: the command is zero at once (a stop decision, a malformed goal)."""
        self.goal = self.goal_time = None
        self.position_reached = self.reached = False
        self.velocity = (0.0, 0.0)

    def set_pose(self, pose: Pose2D, now: float) -> None:
        self._observe(now)
        self.pose, self.pose_time = pose, now

    def clear_pose(self) -> None:
        """Malformed odometry: as if none had come (zero until a valid one)."""
        self.pose = self.pose_time = None
        self.velocity = (0.0, 0.0)

    def _halt(self, mode: str) -> Command:
        self.velocity = (0.0, 0.0)
        return Command(0.0, 0.0, mode)

    def step(self, now: float, dt: float) -> Command:
        """The command at time now, dt [s] after the previous step (the ramp's time step; the
        node gives the control period, or less when a tick came early)."""
        self._observe(now)
        if self.clock_reset:
            self.clock_reset = False
            return self._halt(CLOCK_RESET)
        if self.goal is None:
            return self._halt(IDLE)
        config = self.config
        if config.goal_timeout > 0 and not self.reached \
                and now - self.goal_time > config.goal_timeout:
            self.clear_goal()
            return self._halt(GOAL_TIMEOUT)
        if self.pose is None:
            return self._halt(NO_ODOMETRY)
        if now - self.pose_time > config.odom_timeout:
            return self._halt(STALE_ODOMETRY)
        if self.reached:  # ramp down to zero and hold it, whatever the drift, until a new goal
            linear = ramp(0.0, self.velocity[0], config.max_linear_acceleration,
                          config.max_linear_velocity, dt)
            angular = ramp(0.0, self.velocity[1], config.max_angular_acceleration,
                           config.max_angular_velocity, dt)
            self.velocity = (linear, angular)
            return Command(linear, angular, REACHED)
        command = control(config, self.pose, self.goal, self.velocity, dt, self.position_reached)
        if command.mode == ALIGNING:
            self.position_reached = True
        elif command.mode == REACHED:
            self.position_reached = self.reached = True
        self.velocity = (command.linear, command.angular)
        return command
