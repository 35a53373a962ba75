<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS defaults of lca_ros, loaded through FASTRTPS_DEFAULT_PROFILES_FILE (the variable
     Fast DDS 2.14, ROS 2 Jazzy's, reads; FASTDDS_DEFAULT_PROFILES_FILE is Fast DDS 3's), set by
     lca_ros/graph/env.py unless you set one of them. Discovery: participants announce themselves
     10 times at 50 ms, then every 0.5 s (Fast DDS: 5 at 100 ms, then every 3 s), so a node started
     late, or a `lca-ros node list`, does not wait a 3 s period to be matched. Reliable writers
     send a heartbeat every 0.1 s (Fast DDS: 3 s), so a sample lost on the network is repaired
     within about 0.1 s, not 3 s (each ADMM hop is one sample). Transports, peers and the loopback
     rule stay rmw_fastrtps's (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). Fast DDS's own log lines
     go to stderr (its default consumer writes them to stdout, where they broke a command's JSON). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
<log>
  <use_default>FALSE</use_default>
  <consumer>
    <class>StdoutErrConsumer</class>
    <property><name>stderr_threshold</name><value>Log::Kind::Info</value></property>
  </consumer>
</log>
<profiles>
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
  <data_writer profile_name="lca_ros_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
</dds>
