<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The DDS participant profile of tdectl_ros's executables when the deployment names none
  (tdectl_ros/ros/discovery.py): Fast DDS's defaults except for two discovery settings.
  - initialAnnouncements 30 x 100 ms (default 5 x 100 ms): processes launched together find each
    other within the burst, not at the next periodic announcement 3 s later;
  - leaseAnnouncement 1 s (default 3 s): a process that starts later waits about a second, not
    three, for the ones already running that use this profile.
  For the other processes of a deployment (a robot driver, a recorder):
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(tdectl dds-profile)
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="tdectl_ros_discovery" is_default_profile="true">
    <rtps>
      <builtin>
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
