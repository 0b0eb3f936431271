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

  Discovery timing (applies under LOCALHOST too: rmw_fastrtps starts from this profile's
  participant and writer QoS and replaces only the transports and locators). A launch starts
  ten participants within about 1.5 s on two busy cores; with Fast DDS's defaults (5
  announcements 100 ms apart, then one every 3 s; reliable writers' heartbeat every 3 s) a
  missed announcement or a lost discovery sample held a loop's start-up chain for up to 3 s
  (measured with node-side timestamps: a recorder that did not see its controller's
  participant for 3 s; endpoints known only as _NODE_NAME_UNKNOWN_ for 1 s).
  * 30 initial announcements 100 ms apart: every participant of a launch still announces
    itself while the others come up.
  * One announcement a second after that (lease duration unchanged, 20 s).
  * Reliable writers' heartbeat every 100 ms (a lost sample, including rmw's own
    ros_discovery_info, is repaired within that; it is sent only while samples are unacked).
  bench/bench_graph.py measures the launch; the README gives the numbers.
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
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>fluid_ros_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="fluid_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>100000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
