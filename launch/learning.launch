<launch>
  <!-- Learning trials on the flexible machine of seed 001 (a wirebonder axis):
       simulator (encoder and accelerometer out, force in), trial controller
       (owns the trials: PID on the encoder + eq. 19 feedforward), the offline
       RBF-ILC node and the simulation-only evaluator, each a thin wrapper over the core with a
       node and a nodelet shell.  Lock-step simulated time: the numbers equal
       poi_learn's.  The per-trial table lands in `report` (and the ILC node's
       CSV and MATLAB files beside it). -->
  <arg name="setup" default="$(find poi_motion)/config/flexible_machine.yaml"/>
  <arg name="models" default="$(find poi_motion)/config/flexible_models.yaml"/>
  <arg name="learning" default="$(find poi_motion)/config/flexible_learning.yaml"/>
  <arg name="trials" default="5"/>
  <arg name="error" default=""/>            <!-- encoder | fused | true; empty: the learning file's -->
  <arg name="task" default="default"/>      <!-- default | second -->
  <arg name="seed" default="1"/>
  <arg name="learn" default="true"/>        <!-- false: no ILC node, the rigid-body feedforward every trial -->
  <arg name="nodelets" default="true"/>
  <arg name="report" default=""/>
  <arg name="record" default="false"/>
  <arg name="bag" default="$(eval (report + '/learning.bag') if report != '' else optenv('ROS_HOME', env('HOME') + '/.ros') + '/poi_motion/' + anon('learning') + '/learning.bag')"/>
  <arg name="shutdown_when_done" default="true"/>

  <param name="/use_sim_time" value="true"/>

  <group if="$(arg nodelets)">
    <node pkg="nodelet" type="nodelet" name="poi_manager" args="manager" output="screen" required="true">
      <param name="num_worker_threads" value="2"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="wirebonder_sim" args="load poi_motion/WirebonderSimNodelet poi_manager --no-bond"
          output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="shutdown_when_done" value="$(arg shutdown_when_done)"/>
      <param name="wait_for_evaluator" value="true"/>
      <param name="wait_for_recorder" value="$(arg record)"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="trial_controller" args="load poi_motion/TrialControllerNodelet poi_manager --no-bond"
          output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="models_file" value="$(arg models)"/>
      <param name="learning_file" value="$(arg learning)"/>
      <param name="task" value="$(arg task)"/>
      <param name="trials" value="$(arg trials)"/>
      <param name="learn" value="$(arg learn)"/>
      <param name="error" type="str" value="$(arg error)"/>
    </node>
    <node if="$(arg learn)" pkg="nodelet" type="nodelet" name="rbf_ilc" args="load poi_motion/RbfIlcNodelet poi_manager --no-bond"
          output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="models_file" value="$(arg models)"/>
      <param name="learning_file" value="$(arg learning)"/>
      <param name="error" type="str" value="$(arg error)"/>
      <param name="report" value="$(arg report)"/>
    </node>
  </group>

  <group unless="$(arg nodelets)">
    <node pkg="poi_motion" type="wirebonder_sim_node" name="wirebonder_sim" output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="shutdown_when_done" value="$(arg shutdown_when_done)"/>
      <param name="wait_for_evaluator" value="true"/>
      <param name="wait_for_recorder" value="$(arg record)"/>
    </node>
    <node pkg="poi_motion" type="trial_controller_node" name="trial_controller" output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="models_file" value="$(arg models)"/>
      <param name="learning_file" value="$(arg learning)"/>
      <param name="task" value="$(arg task)"/>
      <param name="trials" value="$(arg trials)"/>
      <param name="learn" value="$(arg learn)"/>
      <param name="error" type="str" value="$(arg error)"/>
    </node>
    <node if="$(arg learn)" pkg="poi_motion" type="rbf_ilc_node" name="rbf_ilc" output="screen" required="true">
      <param name="setup_file" value="$(arg setup)"/>
      <param name="models_file" value="$(arg models)"/>
      <param name="learning_file" value="$(arg learning)"/>
      <param name="error" type="str" value="$(arg error)"/>
      <param name="report" value="$(arg report)"/>
    </node>
  </group>

  <!-- Simulation only: scores each trial from the controller's trial/data and
       the simulator's sim/trial_truth (sim/learning_summary; the table in `report`). -->
  <node pkg="poi_motion" type="learning_evaluator.py" name="learning_evaluator" output="screen">
    <param name="folder" value="$(arg report)"/>
  </node>

  <!-- The trials, the updates and the summaries (the simulator waits for the
       recorder): rbf_ilc_node ~bag:=... relearns from it. -->
  <group if="$(arg record)">
    <node if="$(arg nodelets)" pkg="nodelet" type="nodelet" name="learning_recorder"
          args="load poi_motion/BagRecorderNodelet poi_manager --no-bond" output="screen" required="true">
      <param name="bag" value="$(arg bag)"/>
      <param name="topics" value="controller/trial trial/data feedforward sim/trial_truth sim/learning_summary"/>
      <param name="wait_for" value="trial/data sim/learning_summary"/>
      <param name="close_after" value="sim/learning_summary"/>
    </node>
    <node unless="$(arg nodelets)" pkg="poi_motion" type="bag_recorder_node" name="learning_recorder" output="screen"
          required="true">
      <param name="bag" value="$(arg bag)"/>
      <param name="topics" value="controller/trial trial/data feedforward sim/trial_truth sim/learning_summary"/>
      <param name="wait_for" value="trial/data sim/learning_summary"/>
      <param name="close_after" value="sim/learning_summary"/>
    </node>
  </group>
</launch>
