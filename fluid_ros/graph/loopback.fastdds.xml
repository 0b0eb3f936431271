<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fluid_ros default Fast DDS profile (FASTDDS_DEFAULT_PROFILES_FILE, set only where the user
  has not set one): every participant talks UDPv4 on 127.0.0.1 and nothing else.

  * Loopback only: no DDS traffic leaves this machine, whatever its interfaces.
  * No shared-memory transport: a SIGKILLed peer (a crashed controller, a test's kill)
    leaves SHM ports whose health check can block live publishers for seconds
    (eProsima/Fast-DDS#6535); measured here as 2-3 s late liveliness alarms at the pump.

  Caveat (measured, rmw_fastrtps_cpp 9.3.3): with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
  which every fluid_ros launch and test sets, rmw_fastrtps replaces these transports with
  its own pair, shared memory and UDPv4 on loopback (a node's threads then include
  dds.shm.*). Traffic still stays on 127.0.0.1; the shared-memory part of this profile
  only holds under SUBNET or SYSTEM_DEFAULT.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>fluid_ros_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="fluid_ros_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>fluid_ros_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
