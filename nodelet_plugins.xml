<library path="lib/libpoi_motion_ros">
  <class name="poi_motion/TableSimNodelet" type="poi_motion_ros::TableSimNodelet" base_class_type="nodelet::Nodelet">
    <description>ODE (or exact-model) wafer table: encoder, camera frames, /clock, tf; lock-step with the controller.</description>
  </class>
  <class name="poi_motion/VisionNodelet" type="poi_motion_ros::VisionNodelet" base_class_type="nodelet::Nodelet">
    <description>Die localiser on camera frames; publishes delayed die measurements.</description>
  </class>
  <class name="poi_motion/ControllerNodelet" type="poi_motion_ros::ControllerNodelet" base_class_type="nodelet::Nodelet">
    <description>Fixed-step estimator, PID and ILC feedforward at h_encoder.</description>
  </class>
  <class name="poi_motion/EvaluatorNodelet" type="poi_motion_ros::EvaluatorNodelet" base_class_type="nodelet::Nodelet">
    <description>Scores a simulated run against ground truth (sim/truth): per die SSE, MAE, settling time; writes the report.</description>
  </class>
  <class name="poi_motion/BagRecorderNodelet" type="poi_motion_ros::BagRecorderNodelet" base_class_type="nodelet::Nodelet">
    <description>Records the run's topics into a bag; the simulator waits for it at tick 0 and before shutdown.</description>
  </class>
  <class name="poi_motion/WirebonderSimNodelet" type="poi_motion_ros::WirebonderSimNodelet" base_class_type="nodelet::Nodelet">
    <description>Flexible machine of seed 001 (ODE table + point of interest): learning trials in lock-step.</description>
  </class>
  <class name="poi_motion/TrialControllerNodelet" type="poi_motion_ros::TrialControllerNodelet" base_class_type="nodelet::Nodelet">
    <description>PID on the encoder plus the rational feedforward of eq. 19; switches feedforward at trial boundaries.</description>
  </class>
  <class name="poi_motion/RbfIlcNodelet" type="poi_motion_ros::RbfIlcNodelet" base_class_type="nodelet::Nodelet">
    <description>Offline RBF ILC between trials (seed 001, Algorithm 1): trial data in, theta for the next trial out.</description>
  </class>
</library>
