<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS participant defaults of lca_ros (FASTDDS_DEFAULT_PROFILES_FILE, set by
     lca_ros/graph/env.py unless you set it): discovery only. Participants announce themselves 10
     times at 50 ms, then every 0.5 s (Fast DDS: 5 at 100 ms, then every 3 s), so a node started
     late, or a `lca-ros node list`, does not wait a 3 s period to be matched. Transports, peers and
     the loopback rule stay rmw_fastrtps's (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="lca_ros_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements><count>10</count><period><sec>0</sec><nanosec>50000000</nanosec></period></initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
