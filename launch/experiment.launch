<launch>
  <!-- The closed loop through ROS: table simulator, vision, controller.
       Default: nodelets in one manager, simulated time in lock-step (a run
       gives the numbers of the single-process runner, poi_run). -->
  <arg name="experiment" default="dies"/>       <!-- dies: the die bonder (seed 000); learning: J RBF-ILC trials
                                                     on the flexible machine (seed 001, launch/learning.launch) -->
  <arg name="trials" default="5"/>              <!-- learning: trials in a row -->
  <arg name="error" default=""/>                <!-- learning: encoder | fused | true; empty: config/flexible_learning.yaml's -->
  <arg name="scenario" default="$(find poi_motion)/config/scenario1_hv1.yaml"/>
  <arg name="machine" default="full"/>          <!-- synthetic | full -->
  <arg name="seed" default="1"/>
  <arg name="h_vision_ms" default=""/>          <!-- empty: the scenario's -->
  <arg name="wall_clock_encoder_gap_ticks" default="80"/>  <!-- sim_time false: the controller's encoder window (10 ms) -->
  <arg name="controller_rt_cpu" default="-1"/>  <!-- sim_time false: pin the controller's real-time loop to this CPU (-1: none) -->
  <arg name="sim_rt_cpu" default="-1"/>         <!-- sim_time false: pin the simulator's real-time loop to this CPU (-1: none) -->
  <arg name="controller_rt_priority" default="80"/>  <!-- sim_time false: SCHED_FIFO priority of the controller's loop (0: none) -->
  <arg name="controller_io_rt_priority" default="-1"/>  <!-- sim_time false: SCHED_FIFO priority of the controller's sensor, command and roscpp poll threads (0: none; -1: five below its loop) -->
  <arg name="sim_io_rt_priority" default="-1"/>  <!-- sim_time false: the simulator's command and roscpp poll threads (0: none; -1: five below its loop) -->
  <arg name="rt_poll_thread" default="false"/>  <!-- sim_time false: roscpp's poll thread (all socket reads and writes of a process) at the io priority too -->
  <arg name="sim_rt_priority" default="70"/>    <!-- sim_time false: the simulator's, below the controller's: when both are due on one CPU the controller runs first -->
  <arg name="fusion" default=""/>               <!-- larsen | repropagate; empty: the scenario's -->
  <arg name="bias" default=""/>                 <!-- augmented | threshold | threshold_literal | none -->
  <arg name="nodelets" default="true"/>
  <arg name="sim_time" default="true"/>         <!-- false: wall-clock real-time mode -->
  <arg name="record" default="false"/>          <!-- record a bag (no message lost: the simulator waits for it) -->
  <arg name="report" default=""/>               <!-- a results folder: per-die table and CSV -->
  <arg name="shutdown_when_done" default="true"/>
  <arg name="max_real_time_factor" default="0"/>  <!-- lock-step paced to at most this x real time; 0: unpaced -->
  <arg name="vision_respawn" default="false"/>    <!-- nodes only: restart a vision node that died -->
  <arg name="ack_timeout_s" default="5"/>
  <arg name="summary_listeners" default="0"/>   <!-- hold tick 0 until this many nodes besides the recorder listen to sim/trial_summary -->          <!-- lock-step: wall time a live vision pipeline may take per frame -->
  <!-- default: the report folder's run.bag, else a folder of its own per run under ROS_HOME (never a fixed name in a shared folder) -->
  <arg name="bag" default="$(eval (report + '/run.bag') if report != '' else optenv('ROS_HOME', env('HOME') + '/.ros') + '/poi_motion/' + anon('run') + '/run.bag')"/>

  <include if="$(eval experiment == 'learning')" file="$(find poi_motion)/launch/learning.launch">
    <arg name="trials" value="$(arg trials)"/>
    <arg name="error" value="$(arg error)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="nodelets" value="$(arg nodelets)"/>
    <arg name="report" value="$(arg report)"/>
    <arg name="record" value="$(arg record)"/>
    <arg name="shutdown_when_done" value="$(arg shutdown_when_done)"/>
  </include>

  <group if="$(eval experiment == 'dies')">
    <param name="/use_sim_time" value="$(arg sim_time)"/>

    <!-- What a replay needs: sensors, commands, estimates, ground truth, tf. -->
    <arg name="record_always" value="encoder command state_estimate controller/task sim/truth vision/measurement vision/ack sim/trial_summary tf"/>
    <!-- Wall clock: also the force applied per tick and the command it came from. -->
    <arg name="record_topics" value="$(eval record_always + ' diagnostics' + (' clock' if sim_time else ' applied_force') + (' camera/camera_info camera/image sim/vision_release' if machine == 'full' else ''))"/>

    <group if="$(arg nodelets)">
      <node pkg="nodelet" type="nodelet" name="poi_manager" args="manager" output="screen" required="true">
        <param name="num_worker_threads" value="3"/>
      </node>
      <node pkg="nodelet" type="nodelet" name="table_sim" args="load poi_motion/TableSimNodelet poi_manager --no-bond"
            output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="seed" value="$(arg seed)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
        <param name="lockstep" value="$(arg sim_time)"/>
        <param name="rt_cpu" value="$(arg sim_rt_cpu)"/>
        <param name="rt_priority" value="$(arg sim_rt_priority)"/>
        <param if="$(eval int(sim_io_rt_priority) >= 0)" name="io_rt_priority" value="$(arg sim_io_rt_priority)"/>
        <param name="rt_poll_thread" value="$(arg rt_poll_thread)"/>
        <param name="shutdown_when_done" value="$(arg shutdown_when_done)"/>
        <param name="wait_for_evaluator" value="true"/>
        <param name="wait_for_recorder" value="$(arg record)"/>
        <param name="max_real_time_factor" value="$(arg max_real_time_factor)"/>
        <param name="ack_timeout_s" value="$(arg ack_timeout_s)"/>
      </node>
      <node if="$(arg record)" pkg="nodelet" type="nodelet" name="recorder"
            args="load poi_motion/BagRecorderNodelet poi_manager --no-bond" output="screen" required="true">
        <param name="bag" value="$(arg bag)"/>
        <param name="topics" value="$(arg record_topics)"/>
        <param name="wait_for" value="$(arg record_always)"/>
      </node>
      <node pkg="nodelet" type="nodelet" name="vision" args="load poi_motion/VisionNodelet poi_manager --no-bond"
            output="screen" if="$(eval machine == 'full')">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
      </node>
      <node pkg="nodelet" type="nodelet" name="evaluator" args="load poi_motion/EvaluatorNodelet poi_manager --no-bond"
            output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="report" value="$(arg report)"/>
        <param name="min_summary_subscribers" value="$(eval int(summary_listeners) + (1 if record else 0))"/>
      </node>
      <node pkg="nodelet" type="nodelet" name="controller" args="load poi_motion/ControllerNodelet poi_manager --no-bond"
            output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
        <param name="fusion" value="$(arg fusion)"/>
        <param name="bias" value="$(arg bias)"/>
        <param name="wall_clock" value="$(eval not sim_time)"/>
        <!-- wall clock: the ROS transport stalls for a few ms now and then on a machine without a real-time kernel -->
        <param if="$(eval not sim_time)" name="max_encoder_gap_ticks" value="$(arg wall_clock_encoder_gap_ticks)"/>
        <!-- wall clock: a late command leaves the model's prediction tens to hundreds of um off -->
        <param if="$(eval not sim_time)" name="encoder_gate_um" value="1000"/>
        <param name="rt_cpu" value="$(arg controller_rt_cpu)"/>
        <param name="rt_priority" value="$(arg controller_rt_priority)"/>
        <param if="$(eval int(controller_io_rt_priority) >= 0)" name="io_rt_priority" value="$(arg controller_io_rt_priority)"/>
        <param name="rt_poll_thread" value="$(arg rt_poll_thread)"/>
        <param name="job" value="goal"/>
      </node>
    </group>

    <group unless="$(arg nodelets)">
      <node pkg="poi_motion" type="table_sim_node" name="table_sim" output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="seed" value="$(arg seed)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
        <param name="lockstep" value="$(arg sim_time)"/>
        <param name="rt_cpu" value="$(arg sim_rt_cpu)"/>
        <param name="rt_priority" value="$(arg sim_rt_priority)"/>
        <param if="$(eval int(sim_io_rt_priority) >= 0)" name="io_rt_priority" value="$(arg sim_io_rt_priority)"/>
        <param name="rt_poll_thread" value="$(arg rt_poll_thread)"/>
        <param name="shutdown_when_done" value="$(arg shutdown_when_done)"/>
        <param name="wait_for_evaluator" value="true"/>
        <param name="wait_for_recorder" value="$(arg record)"/>
        <param name="max_real_time_factor" value="$(arg max_real_time_factor)"/>
        <param name="ack_timeout_s" value="$(arg ack_timeout_s)"/>
      </node>
      <node if="$(arg record)" pkg="poi_motion" type="bag_recorder_node" name="recorder" output="screen" required="true">
        <param name="bag" value="$(arg bag)"/>
        <param name="topics" value="$(arg record_topics)"/>
        <param name="wait_for" value="$(arg record_always)"/>
      </node>
      <node pkg="poi_motion" type="vision_node" name="vision" output="screen" if="$(eval machine == 'full')"
            respawn="$(arg vision_respawn)">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
      </node>
      <node pkg="poi_motion" type="evaluator_node" name="evaluator" output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="report" value="$(arg report)"/>
        <param name="min_summary_subscribers" value="$(eval int(summary_listeners) + (1 if record else 0))"/>
      </node>
      <node pkg="poi_motion" type="controller_node" name="controller" output="screen" required="true">
        <param name="scenario_file" value="$(arg scenario)"/>
        <param name="machine" value="$(arg machine)"/>
        <param name="h_vision_ms" value="$(arg h_vision_ms)"/>
        <param name="fusion" value="$(arg fusion)"/>
        <param name="bias" value="$(arg bias)"/>
        <param name="wall_clock" value="$(eval not sim_time)"/>
        <!-- wall clock: the ROS transport stalls for a few ms now and then on a machine without a real-time kernel -->
        <param if="$(eval not sim_time)" name="max_encoder_gap_ticks" value="$(arg wall_clock_encoder_gap_ticks)"/>
        <!-- wall clock: a late command leaves the model's prediction tens to hundreds of um off -->
        <param if="$(eval not sim_time)" name="encoder_gate_um" value="1000"/>
        <param name="rt_cpu" value="$(arg controller_rt_cpu)"/>
        <param name="rt_priority" value="$(arg controller_rt_priority)"/>
        <param if="$(eval int(controller_io_rt_priority) >= 0)" name="io_rt_priority" value="$(arg controller_io_rt_priority)"/>
        <param name="rt_poll_thread" value="$(arg rt_poll_thread)"/>
        <param name="job" value="goal"/>
      </node>
    </group>

    <!-- The job: the scenario's dies (their layout, not their offsets), sent to
         the controller as an action goal; the simulator starts when it is in. -->
    <node pkg="poi_motion" type="send_job.py" name="send_job" output="screen">
      <param name="scenario_file" value="$(arg scenario)"/>
    </node>
  </group>
</launch>
