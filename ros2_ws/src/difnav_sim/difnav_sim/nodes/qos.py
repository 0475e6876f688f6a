"""QoS profiles of the DifNav streams, chosen per stream: the one home for the simulator and
the policy nodes (difnav_policy.nodes.qos re-exports them)."""

from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

# Panoramas and odometry: keep only the newest (a stale one is dropped, never queued). Reliable
# and transient local by default because the simulator is lock-step: it publishes one panorama
# and one odometry per executed goal, and a reader that matches a moment late (a navigator
# started after the episode began) must still get both or the episode stalls.
# Robots' cameras and odometry (volatile, often best effort) are matched with the `sensor_qos`
# parameter: a best-effort volatile reader also matches the simulator's publishers. Those readers
# keep one sample too, not rclpy's sensor-data depth 5: with depth 5 a navigator slower than the
# camera worked through a queue of up to 4 older panoramas (measured: 6 stale decisions after a
# 30 Hz stream ended, `python -m difnav_policy.graph.bench flood --sensor-qos`).
PANORAMA_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
PANORAMA_SENSOR_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                                 reliability=QoSReliabilityPolicy.BEST_EFFORT,
                                 durability=QoSDurabilityPolicy.VOLATILE)
ODOM_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                      reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
ODOM_SENSOR_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                             reliability=QoSReliabilityPolicy.BEST_EFFORT,
                             durability=QoSDurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
EPISODE_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
