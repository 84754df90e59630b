<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults for the test suite only (tests/conftest.py points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already). Discovery timing only:
  a participant announces itself every 0.5 s instead of Fast DDS's 3 s, and ten times at
  50 ms when it starts. On loopback a node started after another then finds it within about
  one second instead of up to three, and each node test starts several. Transports, QoS and
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (applied by rmw_fastrtps on top of these
  defaults) are unchanged: no traffic leaves loopback.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="test_suite_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
