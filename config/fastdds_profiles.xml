<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS (rmw_fastrtps, Fast DDS 2.14 in ROS 2 Jazzy) profile of the eha_ftc_ros processes.

  Applied by eha_ftc_ros itself: every node's start-up (nodes/runtime.py init, also the graph and
  the recorder) and run_scenario's children get FASTRTPS_DEFAULT_PROFILES_FILE pointing here,
  unless FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE is already set, a
  DEFAULT_FASTRTPS_PROFILES.xml is in the working directory, or SKIP_DEFAULT_XML=1 (then the
  user's choice stands).  Another ROS 2 process can use it the same way:
      export FASTRTPS_DEFAULT_PROFILES_FILE=<share/eha_ftc_ros>/config/fastdds_profiles.xml

  Only the default DataWriter profile is set; the ROS QoS of each topic (reliability, durability,
  history, depth) still comes from the code (RMW_FASTRTPS_USE_QOS_FROM_XML is not used).

  heartbeatPeriod 100 ms (Fast DDS default: 3 s).  A reliable reader acknowledges only in answer
  to a writer's heartbeat, and while a writer has unacknowledged samples it heartbeats once a
  period.  At the end of a lockstep run every node waits until its readers have acknowledged
  everything (runtime.wait_acked), so a lagging reader (the recorder) loses nothing; with 3 s that
  wait took 0.8-2.9 s per run even when every reader already had every sample (docs/interfaces.md,
  "Performance").  With 100 ms it is at most ~0.1 s, and a lost sample is repaired within 0.1 s
  instead of 3 s.  The cost is one heartbeat and one acknowledgement per writer and reader every
  100 ms while samples are in flight: about 10 small messages a second each.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="eha_ftc_ros_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
