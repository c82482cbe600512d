<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for the mm processes (scripts/env.sh, the launch file and the tests
     point FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already). Discovery stays as
     ROS_AUTOMATIC_DISCOVERY_RANGE sets it; two things change:
     - The participant lease is 3 s: a process killed with SIGKILL leaves its endpoints in the graph
       until its lease runs out (Fast DDS default 20 s), and meanwhile the stand-in counts two
       publishers on the command topics and refuses motion (case 13).
     - Data goes over UDPv4 only, without the shared-memory transport: a subscriber killed with
       SIGKILL and started again (a crashed driver, the stand-in in case 16) was sometimes matched
       but never got a message over shared memory (Fast DDS 2.14; seen in CI: the restarted
       stand-in had no command for 60 s while the controller kept publishing). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>mm_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="mm_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>mm_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
