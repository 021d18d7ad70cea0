<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for o2o-afford-ros (used through FASTRTPS_DEFAULT_PROFILES_FILE by the
  Makefile, tests/conftest.py and `o2o demo`).

  Why: Fast DDS's default shared-memory transport has a 512 KiB segment per participant,
  and a best-effort message that does not fit is silently dropped. Measured here (two
  processes, best effort, 10 messages each): without this profile a 100k-point cloud
  (1.6 MB) arrived 1 time in 10 and a 1M-point cloud (16 MB) never; with it, 10 in 10
  for both. A 640x480 depth camera cloud is 5-10 MB. This profile gives the shared-memory
  transport a 32 MiB segment and keeps UDPv4 for discovery and for peers that cannot
  share memory. tests/ros/test_msgs.py checks that it is in effect.

  With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (always set by this project) rmw_fastrtps
  keeps these transports, adds its own localhost SHM + UDP pair after them and restricts
  discovery to 127.0.0.1, so nothing leaves the machine.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>o2o_shm_32mib</transport_id>
      <type>SHM</type>
      <!-- 32 MiB = 33554432 bytes: the shared-memory segment of each participant. -->
      <segment_size>33554432</segment_size>
      <!-- The largest message that travels unfragmented through that segment. -->
      <maxMessageSize>33554432</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>o2o_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="o2o_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>o2o_shm_32mib</transport_id>
        <transport_id>o2o_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
