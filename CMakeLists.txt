cmake_minimum_required(VERSION 3.16)
project(poi_motion VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(POI_MOTION_BUILD_TESTS "Build the gtest and Python test suites" ON)
option(POI_MOTION_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

# catkin describes the package to ROS and builds the wrapper; the core
# library below never links it.
set(POI_ROS_COMPONENTS roscpp std_msgs sensor_msgs diagnostic_msgs rosgraph_msgs nodelet tf2_ros cv_bridge
    actionlib actionlib_msgs std_srvs
    image_transport rosbag topic_tools)
find_package(catkin REQUIRED COMPONENTS message_generation ${POI_ROS_COMPONENTS})
add_message_files(FILES
  SimTruth.msg ControllerTask.msg AccelerometerSample.msg EncoderSample.msg VisionMeasurement.msg ForceCommand.msg StateEstimate.msg TrialSummary.msg
  LearningTask.msg SimTrialTruth.msg TrialData.msg FeedforwardParams.msg LearningSummary.msg AppliedForce.msg SupervisorStatus.msg)
add_action_files(FILES PlaceDies.action)
generate_messages(DEPENDENCIES std_msgs sensor_msgs actionlib_msgs)
catkin_package(
  INCLUDE_DIRS include
  LIBRARIES poi_motion_core poi_motion_sim poi_motion_ros
  CATKIN_DEPENDS message_runtime ${POI_ROS_COMPONENTS}
)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET matio)

set(POI_MOTION_WARNINGS -Wall -Wextra -Werror)

# ---------------------------------------------------------------------------
# Core: the controller and everything it computes with (control, estimation,
# vision, learning, identification).  No ROS, no ODE, no matio, no simulator:
# a user's own real-time application links this alone.
add_library(poi_motion_core
  src/validation.cpp
  src/model.cpp
  src/statistics.cpp
  src/estimation/multirate_kf.cpp
  src/estimation/rts_smoother.cpp
  src/estimation/complementary_filter.cpp
  src/control/pid.cpp
  src/control/trajectory.cpp
  src/control/reference_task.cpp
  src/control/basis_ilc.cpp
  src/control/poi_controller.cpp
  src/control/supervisor.cpp
  src/vision/die_localizer.cpp
  src/identification/frf.cpp
  src/identification/plant_models.cpp
  src/learning/lti.cpp
  src/learning/rbf_ilc.cpp
  src/learning/norm_optimal_ilc.cpp
  src/learning/poi_learning.cpp
  src/rt/realtime_loop.cpp
  src/rt/hardware_interface.cpp
)
add_library(poi_motion::core ALIAS poi_motion_core)
target_compile_features(poi_motion_core PUBLIC cxx_std_17)
target_include_directories(poi_motion_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
find_package(Threads REQUIRED)
target_link_libraries(poi_motion_core PUBLIC Eigen3::Eigen ${OpenCV_LIBS} Threads::Threads PRIVATE yaml-cpp)
target_include_directories(poi_motion_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(poi_motion_core PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_motion_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Simulation: the ODE machines, the camera renderer, the scenario files, the
# single-process runner and its metrics, .mat export.  The controller does
# not need it.
add_library(poi_motion_sim
  src/sim/ode_table.cpp
  src/sim/camera.cpp
  src/sim/camera_errors.cpp
  src/sim/lockstep.cpp
  src/experiment/metrics.cpp
  src/experiment/scenario.cpp
  src/experiment/closed_loop.cpp
  src/experiment/series.cpp
  src/experiment/simulated_machine.cpp
  src/experiment/simulated_hardware.cpp
  src/experiment/flexible_trial.cpp
  src/experiment/slip_study.cpp
  src/experiment/camera_study.cpp
  src/io/mat_file.cpp
)
add_library(poi_motion::sim ALIAS poi_motion_sim)
target_link_libraries(poi_motion_sim PUBLIC poi_motion::core PRIVATE yaml-cpp PkgConfig::ODE PkgConfig::MATIO)
target_compile_options(poi_motion_sim PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_motion_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Where the shipped scenarios are installed: the apps' default scenario when
# they run outside the repository (default_scenario_path()).
target_compile_definitions(poi_motion_sim PRIVATE
  POI_MOTION_SHARE_DIR="${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_SHARE_DESTINATION}")

# ---------------------------------------------------------------------------
# ROS 1 wrapper: thin nodes and nodelets over the core.  Debian's pluginlib is
# the ROS 2 one, with its headers under /usr/include/{pluginlib,class_loader}.
add_library(poi_motion_ros
  src/ros/params.cpp
  src/ros/realtime_io.cpp
  src/ros/table_sim_ros.cpp
  src/ros/vision_ros.cpp
  src/ros/controller_ros.cpp
  src/ros/bag_recorder_ros.cpp
  src/ros/evaluator_ros.cpp
  src/ros/wirebonder_sim_ros.cpp
  src/ros/trial_controller_ros.cpp
  src/ros/rbf_ilc_ros.cpp
  src/ros/nodelets.cpp
)
target_include_directories(poi_motion_ros PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  ${catkin_INCLUDE_DIRS} /usr/include/pluginlib /usr/include/class_loader /usr/include/rcpputils /usr/include/rcutils)
target_link_libraries(poi_motion_ros PUBLIC poi_motion::sim ${catkin_LIBRARIES})
target_compile_options(poi_motion_ros PRIVATE ${POI_MOTION_WARNINGS})
add_dependencies(poi_motion_ros ${PROJECT_NAME}_generate_messages_cpp)
foreach(node table_sim vision controller bag_recorder evaluator wirebonder_sim trial_controller rbf_ilc)
  add_executable(${node}_node src/ros/${node}_node.cpp)
  target_link_libraries(${node}_node PRIVATE poi_motion_ros)
  target_compile_options(${node}_node PRIVATE ${POI_MOTION_WARNINGS})
  set_target_properties(${node}_node PROPERTIES INSTALL_RPATH "$ORIGIN/..")
  install(TARGETS ${node}_node RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endforeach()
# Bag replay for tuning (reads the bags of the ROS runs; no master needed).
add_executable(poi_replay src/ros/poi_replay.cpp)
target_link_libraries(poi_replay PRIVATE poi_motion_ros yaml-cpp)
target_compile_options(poi_replay PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_replay PROPERTIES INSTALL_RPATH "$ORIGIN/..")
install(TARGETS poi_replay RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(TARGETS poi_motion_ros
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
install(FILES nodelet_plugins.xml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(DIRECTORY launch/ DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/launch)
install(PROGRAMS scripts/run_launch.py scripts/send_job.py scripts/example_machine_driver.py scripts/learning_evaluator.py scripts/bench_ros_loop.py scripts/bench_realtime.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(FILES scripts/poi_motion_msgs.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

# Single-process closed-loop runner.
add_executable(poi_run src/apps/poi_run.cpp)
target_link_libraries(poi_run PRIVATE poi_motion::sim)
target_compile_options(poi_run PRIVATE ${POI_MOTION_WARNINGS})
# Executables live in lib/poi_motion, the core library in lib: runnable
# without sourcing the workspace.
set_target_properties(poi_run PROPERTIES INSTALL_RPATH "$ORIGIN/..")
# The whole loop in wall-clock real time on the synthetic machine (issue 13).
add_executable(poi_rt_loop src/apps/poi_rt_loop.cpp)
target_link_libraries(poi_rt_loop PRIVATE poi_motion::sim)
target_compile_options(poi_rt_loop PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_rt_loop PROPERTIES INSTALL_RPATH "$ORIGIN/..")
# The slip detector's Monte Carlo study (issue 12).
add_executable(poi_slip_study src/apps/poi_slip_study.cpp)
target_link_libraries(poi_slip_study PRIVATE poi_motion::sim)
target_compile_options(poi_slip_study PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_slip_study PROPERTIES INSTALL_RPATH "$ORIGIN/..")
# The estimators under the faithful camera, with the oracle's floor (issue 14).
add_executable(poi_camera_study src/apps/poi_camera_study.cpp)
target_link_libraries(poi_camera_study PRIVATE poi_motion::sim)
target_compile_options(poi_camera_study PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_camera_study PROPERTIES INSTALL_RPATH "$ORIGIN/..")

install(TARGETS poi_motion_core poi_motion_sim
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
install(TARGETS poi_run poi_slip_study poi_camera_study poi_rt_loop RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/poi_motion/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY config/ DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/config)

# ---------------------------------------------------------------------------
if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)

  function(poi_add_gtest name)
    add_executable(${name} ${ARGN})
    target_link_libraries(${name} PRIVATE poi_motion::sim GTest::gtest GTest::gtest_main)
    target_compile_options(${name} PRIVATE ${POI_MOTION_WARNINGS})
    target_compile_definitions(${name} PRIVATE
      POI_MOTION_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
    add_test(NAME ${name} COMMAND ${name} --gtest_color=no)
  endfunction()

  poi_add_gtest(test_model test/test_model.cpp)
  poi_add_gtest(test_statistics test/test_statistics.cpp)
  poi_add_gtest(test_multirate_kf test/test_multirate_kf.cpp)
  poi_add_gtest(test_rts_smoother test/test_rts_smoother.cpp)
  poi_add_gtest(test_complementary_filter test/test_complementary_filter.cpp)
  poi_add_gtest(test_pid test/test_pid.cpp)
  poi_add_gtest(test_trajectory test/test_trajectory.cpp)
  poi_add_gtest(test_basis_ilc test/test_basis_ilc.cpp)
  poi_add_gtest(test_scenario test/test_scenario.cpp)
  poi_add_gtest(test_closed_loop test/test_closed_loop.cpp)
  poi_add_gtest(test_slip_study test/test_slip_study.cpp)
  poi_add_gtest(test_camera_study test/test_camera_study.cpp)
  poi_add_gtest(test_realtime test/test_realtime.cpp)
  poi_add_gtest(test_hardware_interface test/test_hardware_interface.cpp)
  poi_add_gtest(test_tick_allocations test/test_tick_allocations.cpp)
  poi_add_gtest(test_ode_table test/test_ode_table.cpp)
  poi_add_gtest(test_camera test/test_camera.cpp)
  poi_add_gtest(test_camera_errors test/test_camera_errors.cpp)
  poi_add_gtest(test_die_localizer test/test_die_localizer.cpp)
  poi_add_gtest(test_mat_file test/test_mat_file.cpp)
  poi_add_gtest(test_lockstep test/test_lockstep.cpp)
  poi_add_gtest(test_supervisor test/test_supervisor.cpp)
  poi_add_gtest(test_supervised_loop test/test_supervised_loop.cpp)

  # Independent oracles in Python (SciPy): /usr/bin/python3 has SciPy, the
  # pyenv python3 first on PATH does not.
  add_test(NAME test_model_scipy
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_model_scipy.py
            $<TARGET_FILE:poi_run>)
  # SciPy oracle of the Butterworth design and the zero-phase filters.
  add_executable(poi_filter_tool src/apps/poi_filter_tool.cpp)
  target_link_libraries(poi_filter_tool PRIVATE poi_motion::core)
  target_compile_options(poi_filter_tool PRIVATE ${POI_MOTION_WARNINGS})
  # The layout: src/ mirrors include/, the core needs no simulator, ROS, ODE or matio.
  add_test(NAME test_layout
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_layout.py ${CMAKE_CURRENT_SOURCE_DIR}
            $<TARGET_FILE:poi_motion_core>)
  # run_launch.py: the scripts' roslaunch fails when a node crashed or the run stopped short.
  add_test(NAME test_run_launch COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_run_launch.py)
  # poi_rt_loop (issue 13): a short wall-clock run scores every die from its lock-free telemetry.
  add_test(NAME test_rt_loop COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_rt_loop.py
           $<TARGET_FILE:poi_rt_loop> ${CMAKE_CURRENT_SOURCE_DIR}/config/scenario1_hv1.yaml)
  # Command lines (issue 16): numbers read whole, --help answered, unknown options refused.
  add_test(NAME test_command_lines COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_command_lines.py
           ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION} ${CMAKE_CURRENT_SOURCE_DIR}/config/scenario1_hv1.yaml
           ${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_SHARE_DESTINATION})
  # Network isolation (issue 12): a launch through run_launch.py listens in a namespace of its own, unreachable
  # from outside it; POI_MOTION_NETWORK=host, the control, is reachable.
  add_test(NAME test_network_isolation
    COMMAND ${CATKIN_DEVEL_PREFIX}/env.sh /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_network_isolation.py
            ${CMAKE_CURRENT_SOURCE_DIR}/launch/experiment.launch ${CMAKE_CURRENT_SOURCE_DIR}/test/config/one_die.yaml
            ${CMAKE_CURRENT_SOURCE_DIR}/scripts)
  set_tests_properties(test_network_isolation PROPERTIES TIMEOUT 600)
  add_test(NAME test_complementary_scipy
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_complementary_scipy.py
            $<TARGET_FILE:poi_filter_tool>)

  # The ROS pipeline (starts its own master through rostest).
  find_package(rostest REQUIRED)
  add_rostest(test/pipeline.test ARGS poi_run:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}/poi_run
              bag_dir:=${CMAKE_CURRENT_BINARY_DIR}/test_bags
              DEPENDENCIES poi_run poi_replay table_sim_node vision_node controller_node bag_recorder_node poi_motion_ros)
  add_rostest(test/pipeline.test ARGS poi_run:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}/poi_run
              bag_dir:=${CMAKE_CURRENT_BINARY_DIR}/test_bags nodelets:=false
              DEPENDENCIES poi_run poi_replay table_sim_node vision_node controller_node bag_recorder_node poi_motion_ros)
  add_rostest(test/wall_clock.test ARGS poi_run:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}/poi_run
              DEPENDENCIES table_sim_node controller_node poi_motion_ros)
  add_rostest(test/wall_clock_missed.test ARGS bag_dir:=${CMAKE_CURRENT_BINARY_DIR}/test_bags
              DEPENDENCIES table_sim_node controller_node bag_recorder_node poi_motion_ros)
  add_rostest(test/vision_restart.test ARGS bin_dir:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}
              DEPENDENCIES poi_run table_sim_node vision_node controller_node poi_motion_ros)
  add_rostest(test/vision_respawn.test ARGS bin_dir:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}
              DEPENDENCIES poi_run table_sim_node vision_node controller_node poi_motion_ros)
  add_rostest(test/learning.test ARGS bin_dir:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}
              bag_dir:=${CMAKE_CURRENT_BINARY_DIR}/test_bags
              DEPENDENCIES poi_learn poi_replay wirebonder_sim_node trial_controller_node rbf_ilc_node bag_recorder_node
              poi_motion_ros)
  add_rostest(test/learning_true.test ARGS bin_dir:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}
              bag_dir:=${CMAKE_CURRENT_BINARY_DIR}/test_bags
              DEPENDENCIES poi_learn poi_replay wirebonder_sim_node trial_controller_node rbf_ilc_node bag_recorder_node
              poi_motion_ros)
  add_rostest(test/hardware.test DEPENDENCIES vision_node controller_node poi_motion_ros)
  # The ROS controller's wall-clock loop: no allocation, no lock (the executable exports its
  # pthread interposers, so the shared libraries' calls are counted too).
  add_rostest_gtest(test_ros_loop_allocations test/ros_loop_allocations.test test/test_ros_loop_allocations.cpp)
  target_link_libraries(test_ros_loop_allocations poi_motion_ros GTest::gtest ${CMAKE_DL_LIBS})
  target_compile_options(test_ros_loop_allocations PRIVATE ${POI_MOTION_WARNINGS})
  target_compile_definitions(test_ros_loop_allocations PRIVATE POI_MOTION_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  set_target_properties(test_ros_loop_allocations PROPERTIES ENABLE_EXPORTS ON)
  add_rostest(test/attack.test DEPENDENCIES table_sim_node controller_node evaluator_node poi_motion_ros)
  # The attack catalogue (issue 12; scripts/attack_catalogue.py prints it): field attacks, kills, disk full.
  add_rostest(test/attack_fields.test DEPENDENCIES table_sim_node controller_node evaluator_node poi_motion_ros)
  add_rostest(test/attack_lifecycle.test DEPENDENCIES table_sim_node vision_node controller_node evaluator_node
              bag_recorder_node poi_motion_ros)
  add_rostest(test/attack_vision.test DEPENDENCIES table_sim_node vision_node controller_node evaluator_node poi_motion_ros)
  add_rostest(test/attack_learning.test DEPENDENCIES wirebonder_sim_node trial_controller_node rbf_ilc_node
              poi_motion_ros)
  add_rostest(test/vision_sigkill.test DEPENDENCIES table_sim_node vision_node controller_node evaluator_node poi_motion_ros)
  add_rostest(test/bad_param.test ARGS bin_dir:=${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}
              DEPENDENCIES table_sim_node vision_node controller_node bag_recorder_node wirebonder_sim_node
              trial_controller_node rbf_ilc_node poi_motion_ros)

  # Every rostest has a time-limit and every subprocess of a checker a timeout.
  add_test(NAME test_rostest_hygiene
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_rostest_hygiene.py ${CMAKE_CURRENT_SOURCE_DIR}/test)
  # poi_replay on bags written from poi_run's series (no master): 0 m with the
  # recorded settings, NaN and inf reported as such.
  add_test(NAME test_replay_nonfinite
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_replay_nonfinite.py
            ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION} ${CMAKE_CURRENT_SOURCE_DIR}/test/config/one_die.yaml)
  # The report race: experiment.launch record:=true report:=DIR ten times, every die in every report.
  add_test(NAME test_report_every_die
    COMMAND ${CATKIN_DEVEL_PREFIX}/env.sh /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_report_every_die.py
            $<TARGET_FILE:poi_run> ${CMAKE_CURRENT_SOURCE_DIR}/test/config/three_dies.yaml
            ${CMAKE_CURRENT_SOURCE_DIR}/launch/experiment.launch)
  add_test(NAME test_full_machine_targets
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_full_machine_targets.py
            $<TARGET_FILE:poi_run> ${CMAKE_CURRENT_SOURCE_DIR}/config)
  add_test(NAME test_floor_targets
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_floor_targets.py
            $<TARGET_FILE:poi_run> ${CMAKE_CURRENT_SOURCE_DIR}/config)
endif()

if(POI_MOTION_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(bench_tick test/benchmark/bench_tick.cpp)
    target_link_libraries(bench_tick PRIVATE poi_motion::sim benchmark::benchmark)
    target_compile_options(bench_tick PRIVATE ${POI_MOTION_WARNINGS})
    set_target_properties(bench_tick PROPERTIES INSTALL_RPATH "$ORIGIN/..")
    install(TARGETS bench_tick RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  endif()
  # Localiser accuracy and latency over rendered frames (prints rows).
  add_executable(bench_vision test/benchmark/bench_vision.cpp)
  target_link_libraries(bench_vision PRIVATE poi_motion::sim)
  target_compile_options(bench_vision PRIVATE ${POI_MOTION_WARNINGS})
  set_target_properties(bench_vision PROPERTIES INSTALL_RPATH "$ORIGIN/..")
  install(TARGETS bench_vision RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

# ---------------------------------------------------------------------------
# Learning the point-of-interest feedforward (seed 001): each file adds its
# core sources with target_sources and its tests / benchmarks.
include(cmake/learning.cmake)
include(cmake/identification.cmake)
include(cmake/poi_learn.cmake)
include(cmake/sweep.cmake)
include(cmake/report.cmake)

# ---------------------------------------------------------------------------
# Every test has a timeout, so a hang fails CI instead of blocking it.  The
# longest test takes ~20 s on 2 cores; a test without its own TIMEOUT gets
# 300 s (about 15x).  Tests that set one (test_sweep) keep theirs.
if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  get_property(poi_all_tests DIRECTORY PROPERTY TESTS)
  foreach(t IN LISTS poi_all_tests)
    get_test_property(${t} TIMEOUT poi_timeout)
    if(NOT poi_timeout)
      set_tests_properties(${t} PROPERTIES TIMEOUT 300)
    endif()
  endforeach()
endif()
