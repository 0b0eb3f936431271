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

  Receive buffers: 1 MiB per UDP socket (the kernel doubles it, capped at net.core.rmem_max;
  Linux's default is 208 KiB). Whatever rmw_fastrtps does with the transports under
  LOCALHOST (above), this buffer size reaches every 127.0.0.1 listening socket (measured
  with `ss -uam`: rb 2 MiB; test_graph reads it back from the kernel). With the
  default, the discovery bursts of a launch (every participant sends all its endpoints to
  every other at once, while two busy cores leave a receive thread unscheduled) overflowed
  the metatraffic sockets: 546-2818 datagrams dropped per two-loop launch (/proc/net/snmp
  RcvbufErrors), each a discovery step repaired only at the next heartbeat (1 s for
  endpoints) or announcement. With 1 MiB: none dropped.

  Discovery timing (applies under LOCALHOST too: rmw_fastrtps starts from this profile's
  participant QoS and replaces only the transports and locators). A launch starts ten
  participants within about 1.5 s on two busy cores; with Fast DDS's default of 5
  announcements 100 ms apart, then one every 3 s, a participant that missed them was found
  only by the next periodic one (measured with node-side timestamps: a recorder that did not
  see its controller's participant for 3 s, holding the loop's start-up chain). Here: 15
  announcements 100 ms apart, so every participant of a launch announces itself while the
  others come up. The periodic announcement and the writers' heartbeat keep their defaults
  (3 s): a participant sends both to peers that may have been SIGKILLed, and a send to a
  dead peer's shared-memory port can block the sender's event thread (above). With 1 s
  announcements and a 100 ms heartbeat, one CI run's pump raised a killed controller's
  liveliness alarm after 3.3 s (limit 3 s); not shown to be the cause, but not worth the risk.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>fluid_ros_udp_loopback</transport_id>
        <type>UDPv4</type>
        <receiveBufferSize>1048576</receiveBufferSize>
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
              <count>15</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>fluid_ros_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
