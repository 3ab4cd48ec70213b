<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of replay's fast mode (eha_ftc_ros/cli/player.py), applied by replay itself
  unless the user chose a profile (the same rules as config/fastdds_profiles.xml).

  heartbeatPeriod 5 ms (Fast DDS default: 3 s; the nodes' profile: 100 ms).  The fast mode
  publishes as fast as its readers acknowledge, waiting for their acknowledgements every
  "ack-every" messages; a reliable reader acknowledges only in answer to a heartbeat, so the
  heartbeat period paces that wait (measured: 1201 samples of a 3-topic replay in 1.1 s, against
  16 s with the default period).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="eha_replay_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>5000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
