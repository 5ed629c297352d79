<?xml version="1.0" encoding="UTF-8"?>
<!--
  tmaze's default Fast DDS participant: discovery and data on this machine only, every UDP
  socket bound to 127.0.0.1. It does what ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST does (no
  multicast; 127.0.0.1 as initial peer, participant ids 0..31; shared memory for data), except
  that rmw_fastrtps's LOCALHOST mode adds a UDP transport on every interface, and this one
  listens and sends on loopback alone. tmaze_contract.env applies it (with the range
  SYSTEM_DEFAULT, so that rmw_fastrtps leaves it as it is) unless discovery was widened.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tmaze_udp_loopback</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>tmaze_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tmaze_loopback" is_default_profile="true">
    <rtps>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>tmaze_udp_loopback</transport_id>
        <transport_id>tmaze_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <!--
    A reliable writer announces what it has sent (a heartbeat) every 3 s by default, and a
    reader that missed a message (its process starved of CPU) holds back everything after it
    until the next heartbeat names the gap: a recorder stopped for half a second mid-episode got
    no more of some topics for up to 3 s, and lost them when it was stopped at the episode's
    end. Every 0.1 s instead (test_recorder's starved-recorder test).
  -->
  <data_writer profile_name="tmaze_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
