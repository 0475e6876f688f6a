"""`ros2 run difnav_policy waypoint_follower`: a small goal -> /cmd_vel controller for robots
without Nav2 (and the executor of the navigator's goals in the tests).

Subscribes /waypoint_goal (geometry_msgs/PoseStamped, in the odometry frame), /odom
(nav_msgs/Odometry) and /stop (difnav_msgs/StopDecision); publishes /cmd_vel
(geometry_msgs/Twist: linear.x and angular.z of a differential-drive base) every control period
of the node's clock (sim time under use_sim_time). All names are remappable
(`--ros-args -r cmd_vel:=/base/cmd_vel`), the parameters are in config/waypoint_follower.yaml.
The control law and its limits are difnav_policy.robot.follower (plain Python).

The command is zero, at once:
- with no goal: none yet, one reached (ramped down to zero first), one cleared;
- on /stop with stop=true: the goal is cleared and the robot holds still until the next goal
  (the navigator publishes no goal after its stop; a new goal, in a new episode, is followed);
- when goals stop coming (goal_timeout since the last one) or odometry does (odom_timeout);
- on a malformed goal or odometry (not finite): a throttled error line, the goal or odometry is
  dropped, the node lives on;
- on a goal whose frame_id is not the odometry's frame_id (an error line; the current goal is
  dropped too: the sender meant something else);
- when the clock jumps backwards (a restarted simulator or bag): the controller is reset;
- once more at shutdown (SIGINT, SIGTERM), before the node exits with status 0.

QoS: /odom best effort + volatile, so it matches every odometry publisher (reliable or best
effort, volatile or transient local); /waypoint_goal and /stop reliable (the navigator's command
QoS); /cmd_vel reliable, keep last 1 (matches reliable and best-effort subscribers).
Imports neither difnav_sim nor the model: a robot installs difnav_msgs, difnav_common and difnav_policy only.
"""

import math

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from difnav_common.qos import CMD_VEL_PUBLISHER_QOS, COMMAND_QOS, GOAL_QOS, sensor_reader_qos
from difnav_common.signals import run_node
from difnav_msgs.msg import StopDecision
from difnav_policy.robot.follower import (ALIGNING, CLOCK_RESET, DRIVING, GOAL_TIMEOUT, IDLE,
                                          MOVING, NO_ODOMETRY, REACHED, ROTATING, STALE_ODOMETRY,
                                          FollowerConfig, Goal, Pose2D, WaypointFollower,
                                          yaw_from_quaternion)


# Parameter -> description; the controller's parameters are FollowerConfig's fields.
CONTROLLER_PARAMETERS = {
    "max_linear_velocity": "largest forward speed commanded [m/s]; the base never reverses",
    "max_angular_velocity": "largest |angular z| commanded [rad/s]",
    "max_linear_acceleration": "largest change of the linear command per second [m/s^2] "
                               "(the safety stops are immediate zeros)",
    "max_angular_acceleration": "largest change of the angular command per second [rad/s^2]",
    "goal_tolerance": "the goal position is reached within this distance [m] (Nav2's "
                      "xy_goal_tolerance)",
    "yaw_tolerance": "the goal heading is reached within this error [rad] (with align_heading)",
    "align_heading": "at the goal position turn in place to the goal's orientation before the "
                     "goal counts as reached; false: ignore the orientation",
    "linear_gain": "forward speed target = linear_gain * distance near the goal [1/s]",
    "heading_gain": "angular speed target = heading_gain * heading error [1/s]",
    "rotate_in_place_angle": "a goal further off the heading than this [rad] (behind, aside) "
                             "is turned to in place before driving",
    "goal_timeout": "zero velocity when no new goal came for this long [s] (the navigator "
                    "publishes one per decision: longer than a waypoint takes); 0 disables",
    "odom_timeout": "zero velocity when no odometry came for this long [s]",
}
DEFAULTS = FollowerConfig()


def describe(text, dynamic=False):
    # dynamic typing lets `-p max_linear_velocity:=1` (an integer) through; values are checked
    return ParameterDescriptor(description=text, dynamic_typing=dynamic)


def _stamp(msg) -> str:
    return f"{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"


class WaypointFollowerNode(Node):
    def __init__(self, **node_options):
        """node_options: rclpy Node keyword arguments (namespace, parameter_overrides, ...)."""
        super().__init__("waypoint_follower", **node_options)
        for name, text in CONTROLLER_PARAMETERS.items():
            default = getattr(DEFAULTS, name)
            self.declare_parameter(name, default, describe(text, not isinstance(default, bool)))
        self.declare_parameter("control_rate", 20.0, describe(
            "rate of the control loop and of /cmd_vel [Hz], on the node's clock", True))
        self.declare_parameter("publish_zero_when_idle", True, describe(
            "keep publishing zero /cmd_vel while there is nothing to follow; false: publish "
            "zero once when the robot goes idle, then nothing (another source may drive it)"))

        values = {}
        for name in CONTROLLER_PARAMETERS:
            value = self.get_parameter(name).value
            if isinstance(getattr(DEFAULTS, name), bool):
                values[name] = value
            else:
                values[name] = self._number(name, value)
        self.config = FollowerConfig(**values)  # ValueError: a clear startup error
        rate = self._number("control_rate", self.get_parameter("control_rate").value)
        if not rate > 0:
            raise ValueError(f"parameter 'control_rate' must be > 0, got {rate}")
        self.period = 1.0 / rate
        self.publish_zero_when_idle = self.get_parameter("publish_zero_when_idle").value
        if not isinstance(self.publish_zero_when_idle, bool):
            raise ValueError("parameter 'publish_zero_when_idle' must be true or false")

        self.follower = WaypointFollower(self.config)
        self.odom_frame = None      # frame_id of the latest odometry
        self.goal_frame = None      # frame_id of the current goal
        self.last_tick = None
        self.last_mode = None
        self.zero_published = False  # the latest /cmd_vel published was zero
        self.cmd_vel = self.create_publisher(Twist, "cmd_vel", CMD_VEL_PUBLISHER_QOS)
        self.goal_sub = self.create_subscription(PoseStamped, "waypoint_goal", self.on_goal,
                                                 GOAL_QOS)
        self.odom_sub = self.create_subscription(Odometry, "odom", self.on_odometry,
                                                 sensor_reader_qos())
        self.stop_sub = self.create_subscription(StopDecision, "stop", self.on_stop, COMMAND_QOS)
        self.timer = self.create_timer(self.period, self.on_timer)
        c = self.config
        self.get_logger().info(
            f"following {self.goal_sub.topic_name} with odometry {self.odom_sub.topic_name} -> "
            f"{self.cmd_vel.topic_name} at {rate:g} Hz: v <= {c.max_linear_velocity:g} m/s, "
            f"w <= {c.max_angular_velocity:g} rad/s, a <= {c.max_linear_acceleration:g} m/s^2, "
            f"{c.max_angular_acceleration:g} rad/s^2, tolerance {c.goal_tolerance:g} m, "
            f"timeouts goal {c.goal_timeout:g} s, odometry {c.odom_timeout:g} s")

    @staticmethod
    def _number(name, value) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"parameter '{name}' must be a number, got {value!r}")
        return float(value)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------------------ inputs
    def on_goal(self, msg: PoseStamped):
        now = self.now()
        p, q = msg.pose.position, msg.pose.orientation
        try:
            goal = Goal(float(p.x), float(p.y),
                        yaw_from_quaternion(float(q.x), float(q.y), float(q.z), float(q.w)))
        except ValueError as error:
            self.drop_goal(f"goal rejected ({error}, stamp {_stamp(msg)})", throttle=True)
            return
        frame = msg.header.frame_id
        if self.odom_frame is not None and frame != self.odom_frame:
            self.drop_goal(f"goal rejected: frame '{frame}' is not the odometry frame "
                           f"'{self.odom_frame}' (goals must be in the frame of "
                           f"{self.odom_sub.topic_name})")
            return
        new = goal != self.follower.goal
        self.follower.set_goal(goal, now)
        self.goal_frame = frame
        if new:
            heading = "" if goal.yaw is None else f", heading {goal.yaw:.2f} rad"
            self.get_logger().info(f"goal ({goal.x:.2f}, {goal.y:.2f}){heading} in '{frame}'")

    def on_odometry(self, msg: Odometry):
        now = self.now()
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        try:
            yaw = yaw_from_quaternion(float(q.x), float(q.y), float(q.z), float(q.w))
            if yaw is None:
                raise ValueError("orientation is the zero quaternion")
            pose = Pose2D(float(p.x), float(p.y), yaw)
        except ValueError as error:
            self.follower.clear_pose()
            self.publish(0.0, 0.0)
            self.get_logger().error(f"odometry rejected ({error}, stamp {_stamp(msg)}); zero "
                                    "velocity until valid odometry", throttle_duration_sec=2.0)
            return
        frame = msg.header.frame_id
        if frame != self.odom_frame:
            if self.odom_frame is not None:
                self.get_logger().warning(f"odometry frame changed from '{self.odom_frame}' "
                                          f"to '{frame}'")
            self.odom_frame = frame
        if self.follower.goal is not None and self.goal_frame != frame:
            self.drop_goal(f"goal rejected: frame '{self.goal_frame}' is not the odometry frame "
                           f"'{frame}' (goals must be in the frame of {self.odom_sub.topic_name})")
        self.follower.set_pose(pose, now)

    def on_stop(self, msg: StopDecision):
        if not msg.stop:
            return
        had_goal = self.follower.goal is not None
        self.follower.clear_goal()
        self.goal_frame = None
        self.publish(0.0, 0.0)
        cleared = ", goal cleared" if had_goal else ""
        self.get_logger().info(f"stop decision: zero velocity{cleared}; the next goal is followed")

    def drop_goal(self, why: str, throttle: bool = False):
        self.follower.clear_goal()
        self.goal_frame = None
        self.publish(0.0, 0.0)
        if throttle:  # malformed input may come at the sender's rate
            self.get_logger().error(f"{why}; zero velocity", throttle_duration_sec=2.0)
        else:
            self.get_logger().error(f"{why}; zero velocity")

    # ------------------------------------------------------------------------------ output
    def on_timer(self):
        now = self.now()
        dt = self.period if self.last_tick is None else min(max(now - self.last_tick, 0.0),
                                                           self.period)
        self.last_tick = now
        command = self.follower.step(now, dt)
        self.report(command, now)
        if command.is_zero and self.zero_published and not self.publish_zero_when_idle:
            return
        self.publish(command.linear, command.angular)

    def report(self, command, now):
        """A log line per change of mode (the throttled ones repeat while it lasts)."""
        mode, changed = command.mode, command.mode != self.last_mode
        self.last_mode = mode
        log, f = self.get_logger(), self.follower
        if mode == CLOCK_RESET:
            log.warning("the clock went backwards: controller reset (goal and odometry "
                        "dropped), zero velocity")
        elif mode == GOAL_TIMEOUT:
            log.warning(f"no new goal for {self.config.goal_timeout:g} s: goal given up, zero "
                        "velocity")
        elif mode == STALE_ODOMETRY:
            log.warning(f"odometry on {self.odom_sub.topic_name} is "
                        f"{now - f.pose_time:.2f} s old (odom_timeout "
                        f"{self.config.odom_timeout:g} s): zero velocity",
                        throttle_duration_sec=2.0)
        elif mode == NO_ODOMETRY:
            log.warning(f"a goal but no odometry on {self.odom_sub.topic_name} yet: zero velocity",
                        throttle_duration_sec=2.0)
        elif changed and mode == REACHED and f.goal is not None and f.pose is not None:
            log.info(f"goal reached: {math.hypot(f.goal.x - f.pose.x, f.goal.y - f.pose.y):.2f} m "
                     f"from ({f.goal.x:.2f}, {f.goal.y:.2f})")
        elif changed and mode in MOVING:
            verb = {ROTATING: "turning in place toward", DRIVING: "driving to",
                    ALIGNING: "turning to the heading of"}[mode]
            log.debug(f"{verb} the goal")
        elif changed and mode == IDLE:
            log.debug("idle")

    def publish(self, linear: float, angular: float):
        twist = Twist()
        twist.linear.x, twist.angular.z = float(linear), float(angular)
        self.cmd_vel.publish(twist)
        self.zero_published = linear == 0.0 and angular == 0.0

    def publish_zero_and_wait(self, timeout: float = 0.5):
        """The shutdown zero, waited for until every reliable subscriber has it (or timeout)."""
        self.publish(0.0, 0.0)
        try:
            self.cmd_vel.wait_for_all_acked(Duration(seconds=timeout))
        except Exception:  # noqa: BLE001 - best effort at shutdown: the zero is published
            pass


def main(argv=None):
    def publish_zero(node):
        if node.context.ok():
            node.publish_zero_and_wait()
            node.get_logger().info("shutdown: zero velocity published")
    return run_node(WaypointFollowerNode, "waypoint_follower", (ValueError, ParameterException),
                    on_exit=publish_zero, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
