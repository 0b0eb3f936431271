<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fluid_ros default Fast DDS profile (FASTDDS_DEFAULT_PROFILES_FILE, set only where the user
  has not set one): every participant talks UDPv4 on 127.0.0.1 and nothing else.

  * Loopback only: no DDS traffic leaves this machine, whatever its interfaces.
  * No shared-memory transport: a SIGKILLed peer (a crashed controller, a test's kill)
    leaves SHM ports whose health check can block live publishers for seconds
    (eProsima/Fast-DDS#6535); measured here as 2-3 s late liveliness alarms at the pump.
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
