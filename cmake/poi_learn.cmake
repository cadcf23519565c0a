# Seed 001's learning experiments: the glue shared by poi_learn and the ROS
# RBF-ILC node, and the single-process runner.
add_executable(poi_learn src/apps/poi_learn.cpp)
target_link_libraries(poi_learn PRIVATE poi_motion::sim)
target_compile_options(poi_learn PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_learn PROPERTIES INSTALL_RPATH "$ORIGIN/..")
install(TARGETS poi_learn RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  poi_add_gtest(test_poi_learning test/test_poi_learning.cpp)
endif()
