<?xml version="1.0" encoding="UTF-8" ?>
<!--
  One host, UDP over the loopback interface only, no shared memory (tdectl_ros/ros/discovery.py).
  Use it with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (with LOCALHOST, rmw_fastrtps of ROS 2
  Jazzy adds its own shared-memory and UDP transports to any profile):
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(tdectl dds-profile --loopback-udp)
  The test suite runs on it (test/conftest.py). Its discovery settings are those of
  fastdds_discovery.xml; maxInitialPeersRange 32 is what rmw_fastrtps sets for LOCALHOST.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tdectl_ros_loopback_udpv4</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tdectl_ros_loopback_udp" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>tdectl_ros_loopback_udpv4</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
