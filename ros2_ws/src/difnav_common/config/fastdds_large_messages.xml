<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for DifNav's large messages (env.sh sets FASTDDS_DEFAULT_PROFILES_FILE to this
  file unless the user has set one).

  A 12 x 128 x 128 RGB-D panorama is about 1.38 MB (12 x 49 KB rgb8 + 12 x 64 KB 32FC1). Fast DDS's
  default shared-memory segment is 512 KB: such a message does not fit and goes out as UDP
  fragments instead, which on one machine measured 2.8 closed-loop decisions/s with 2.7 s p95
  stalls, and best-effort readers received nothing. An 8 MB segment holds several panoramas in
  flight; 4 MB UDP socket buffers keep the UDP path (other machines, or a process that cannot map
  the segment) from dropping fragments. The kernel caps socket buffers at net.core.rmem_max /
  wmem_max: raise those to 4194304 or more on a robot (sysctl) for the UDP buffers to apply.

  Only transports change: discovery (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS,
  ROS_DOMAIN_ID) and every topic's QoS stay as ROS sets them.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>difnav_shm</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>difnav_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="difnav_large_messages" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>difnav_shm</transport_id>
        <transport_id>difnav_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
