"""What both ends of the DifNav streams share, with nothing of the simulator or the model: the
observation contract and the Panorama codec (observation), the QoS of every stream (qos) and the
SIGINT/SIGTERM handling of every node process (signals). A robot installs difnav_msgs,
difnav_common and difnav_policy; the simulator imports this package too."""
