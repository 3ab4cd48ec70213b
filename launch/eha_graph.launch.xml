<!--
  The EHA node graph: plant, fault_injector, estimator, controller, optionally the recorder and
  the Foxglove live view. Needs a ROS 2 install with ros2launch (the PyPI wheels have none):

    ros2 launch eha_ftc_ros eha_graph.launch.xml
    ros2 launch eha_ftc_ros eha_graph.launch.xml mode:=lockstep record:=true bag:=bags/run1
    ros2 launch eha_ftc_ros eha_graph.launch.xml ftc:=false rate_hz:=200.0 live_view:=true
    ros2 launch eha_ftc_ros eha_graph.launch.xml mode:=lockstep record:=true faulty_sensor:=head_pressure \
      scenario:=SHARE/config/scenarios/paper_head_fault.yaml gains:=SHARE/config/uio_gains_head.yaml

  Every file comes from the package's share directory unless given.
-->
<launch>
  <arg name="mode" default="realtime" description="realtime (timers at rate_hz) or lockstep (the plant waits for each command, runs the scenario once)"/>
  <arg name="rate_hz" default="1000.0" description="realtime: the plant's sample rate, Hz"/>
  <arg name="ftc" default="true" description="controller compensates the estimated fault (ftc_enabled)"/>
  <arg name="scenario" default="$(find-pkg-share eha_ftc_ros)/config/scenarios/paper.yaml" description="scenario YAML"/>
  <arg name="gains" default="$(find-pkg-share eha_ftc_ros)/config/uio_gains.yaml" description="estimator gains (synthesize_gains output, a ROS params file)"/>
  <arg name="faulty_sensor" default="rod_pressure" description="record: the faulty sensor of the gains (rod_pressure, or head_pressure with uio_gains_head.yaml); the recorder expects its /eha/estimate/fault/SENSOR topic"/>
  <arg name="record" default="false" description="record every /eha topic, /diagnostics and /clock into the bag directory 'bag'"/>
  <arg name="bag" default="bags/eha_graph" description="record: output bag directory (must not exist)"/>
  <arg name="live_view" default="false" description="serve the graph to Foxglove on ws://localhost:8765"/>
  <arg name="use_sim_time" default="false" description="the nodes' ROS clock follows the plant's /clock (tools only: every time the nodes use comes from the sample stamps; costs one /clock callback per node per sample)"/>

  <node pkg="eha_ftc_ros" exec="plant" name="plant" output="screen" unless="$(var record)">
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="rate_hz" value="$(var rate_hz)"/>
  </node>
  <!-- record:=true: the same plant, but in lockstep it starts sample 0 only once the recorder has
       matched every topic of the graph and subscribed its ready topic (as run_scenario does), so
       the bag holds every sample; realtime ignores wait_for_subscribers -->
  <node pkg="eha_ftc_ros" exec="plant" name="plant" output="screen" if="$(var record)">
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="rate_hz" value="$(var rate_hz)"/>
    <param name="wait_for_subscribers" value="['/eha_ftc_ros/recorder_ready:1']"/>
  </node>
  <node pkg="eha_ftc_ros" exec="fault_injector" name="fault_injector" output="screen">
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="eha_ftc_ros" exec="estimator" name="estimator" output="screen">
    <param from="$(var gains)"/>
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="eha_ftc_ros" exec="controller" name="controller" output="screen">
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="ftc_enabled" value="$(var ftc)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <!-- expect_topics: every topic the lockstep graph publishes (run_scenario.expected_topics), with
       the estimate/fault topic of the gains' faulty sensor (arg faulty_sensor); /diagnostics from the
       four nodes and the recorder. While one is missing the recorder logs which, every 5 s. -->
  <node pkg="eha_ftc_ros" exec="record" name="recorder" output="screen" if="$(var record)">
    <param name="output" value="$(var bag)"/>
    <param name="ready_topic" value="/eha_ftc_ros/recorder_ready"/>
    <param name="expect_topics" value="[/clock, /eha/sensors/raw/all, /eha/sensors/raw/position, /eha/sensors/raw/head_pressure, /eha/sensors/raw/rod_pressure, /eha/truth/joint_state, /eha/truth/head_pressure, /eha/truth/rod_pressure, /eha/sensors/all, /eha/sensors/position, /eha/sensors/head_pressure, /eha/sensors/rod_pressure, /eha/fault/injected/position, /eha/fault/injected/head_pressure, /eha/fault/injected/rod_pressure, /eha/estimate/alpha, /eha/estimate/joint_state, /eha/estimate/head_pressure, /eha/estimate/rod_pressure, /eha/estimate/residual, /eha/estimate/fault/$(var faulty_sensor), /eha/pump/command, /eha/reference, '/diagnostics:5']"/>
  </node>
  <node pkg="eha_ftc_ros" exec="live_view" name="live_view" output="screen" if="$(var live_view)"/>
</launch>
