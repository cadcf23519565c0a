<?xml version="1.0"?>
<package format="3">
  <name>poi_motion</name>
  <version>0.1.0</version>
  <description>
    Real-time motion control of a point of interest the encoder cannot see:
    multi-rate delayed-measurement Kalman filter fusing an 8 kHz encoder with a
    slow, delayed camera, PID on the fused estimate and learned feedforward (ILC).
    The core is ROS-free; a ROS 1 wrapper sits on top.
  </description>
  <maintainer email="dev@poi-motion.invalid">poi_motion developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>
  <depend>roscpp</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>nodelet</depend>
  <depend>tf2_ros</depend>
  <depend>cv_bridge</depend>
  <depend>image_transport</depend>
  <depend>rosbag</depend>
  <depend>topic_tools</depend>
  <depend>actionlib</depend>
  <depend>actionlib_msgs</depend>
  <depend>std_srvs</depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <test_depend>rostest</test_depend>
  <test_depend>tf2_msgs</test_depend>  <!-- the contract checks read /tf_static's type -->
  <depend>eigen</depend>
  <depend>yaml-cpp</depend>
  <depend>libopencv-dev</depend>
  <depend>opende</depend>            <!-- rosdep key of ODE (Debian: libode-dev) -->
  <depend>matio</depend>             <!-- rosdep key of matio (Debian: libmatio-dev) -->
  <depend>boost</depend>
  <depend>pluginlib</depend>         <!-- the nodelets' class_list_macros -->
  <depend>geometry_msgs</depend>     <!-- the table's and the camera's transforms -->
  <exec_depend>python3-matplotlib</exec_depend>  <!-- poi_report.py's figures -->
  <exec_depend>rosbash</exec_depend>  <!-- rosrun, as the README writes it -->

  <test_depend>gtest</test_depend>
  <test_depend>benchmark</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>catkin</build_type>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
  </export>
</package>
