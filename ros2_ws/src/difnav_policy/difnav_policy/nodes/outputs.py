"""What every decision-making node (navigator, baselines) publishes.

One decision gives /candidate_waypoints (every sample), /stop (every decision) and, unless it
stops, /waypoint_goal, all stamped alike in the odometry frame.
"""

import math

from geometry_msgs.msg import Pose, PoseArray, PoseStamped

from difnav_common.qos import COMMAND_QOS
from difnav_msgs.msg import StopDecision
from difnav_policy.nodes.conversions import set_yaw


def _heading(xyz, pose) -> float:
    return math.atan2(float(xyz[1]) - pose[1], float(xyz[0]) - pose[0])


class DecisionPublishers:
    def __init__(self, node):
        self.node = node
        self.goal = node.create_publisher(PoseStamped, "waypoint_goal", COMMAND_QOS)
        self.stop = node.create_publisher(StopDecision, "stop", COMMAND_QOS)
        self.samples = node.create_publisher(PoseArray, "candidate_waypoints", COMMAND_QOS)

    def publish(self, pose, frame: str, stop: bool, waypoint=None, samples=(),
                predicted_distance: float = math.nan, threshold: float = math.nan,
                heading: float = math.nan) -> None:
        """heading: the goal's yaw (NaN: face the waypoint). A goal at the agent's own position
        with a heading is a turn in place."""
        now = self.node.get_clock().now().to_msg()
        array = PoseArray()
        array.header.stamp, array.header.frame_id = now, frame
        for xyz in samples:
            sample = Pose()
            sample.position.x, sample.position.y, sample.position.z = (float(v) for v in xyz)
            set_yaw(sample.orientation, _heading(xyz, pose))
            array.poses.append(sample)
        self.samples.publish(array)

        decision = StopDecision(stop=bool(stop), predicted_distance=float(predicted_distance),
                                threshold=float(threshold))
        decision.header.stamp, decision.header.frame_id = now, frame
        self.stop.publish(decision)
        if stop:
            return
        goal = PoseStamped()
        goal.header.stamp, goal.header.frame_id = now, frame
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (
            float(v) for v in waypoint)
        set_yaw(goal.pose.orientation, heading if math.isfinite(heading) else _heading(waypoint, pose))
        self.goal.publish(goal)
