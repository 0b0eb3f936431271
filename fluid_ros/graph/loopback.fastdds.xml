<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fluid_ros default Fast DDS profile (FASTDDS_DEFAULT_PROFILES_FILE, set only where the user
  has not set one): every participant talks UDPv4 on 127.0.0.1 and nothing else.

  * Loopback only: no DDS traffic leaves this machine, whatever its interfaces.
  * No shared-memory transport: a SIGKILLed peer (a crashed controller, a test's kill)
    leaves SHM ports whose health check can block live publishers for seconds
    (eProsima/Fast-DDS#6535); measured here as 2-3 s late liveliness alarms at the pump.
  * Reliable writers send a heartbeat every 50 ms (Fast DDS: 3 s) while a sample is
    unacknowledged. Acknowledgements answer heartbeats, so with 3 s a writer learns that
    its last sample arrived only up to 3 s later: the patient's "until the recorder has
    the session end" (wait_for_all_acked, nodes/patient.py) always ran into its 0.5 s
    limit. A lost sample is repaired sooner too. Heartbeats stop once all is acknowledged.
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
    <data_writer profile_name="fluid_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>50000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
