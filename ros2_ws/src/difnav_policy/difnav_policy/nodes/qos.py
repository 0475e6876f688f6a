"""QoS profiles of the DifNav streams for the policy nodes: those of difnav_sim.nodes.qos, the
simulator's, so both ends of every stream use one definition."""

from difnav_sim.nodes.qos import (COMMAND_QOS, EPISODE_QOS, ODOM_QOS, ODOM_SENSOR_QOS,  # noqa: F401
                                  PANORAMA_QOS, PANORAMA_SENSOR_QOS, declare_sensor_qos,
                                  incompatible_qos_callbacks, incompatible_qos_message,
                                  sensor_reader_qos)
