<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for the mm processes (scripts/env.sh and the tests point
     FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already). Only the liveliness of a
     participant changes: a process killed with SIGKILL leaves its endpoints in the graph until its
     lease runs out (Fast DDS default 20 s), and meanwhile the stand-in counts two publishers on the
     command topics and refuses motion (case 13). With a 3 s lease a restarted controller drives
     again about 3 s after its restart. Discovery stays as ROS_AUTOMATIC_DISCOVERY_RANGE sets it. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="mm_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
