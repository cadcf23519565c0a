# Learning (seed 001): rational-basis ILC, polynomial-basis and norm-optimal
# baselines.  Included at the end of CMakeLists.txt.


if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  poi_add_gtest(test_rbf_ilc test/test_rbf_ilc.cpp)
endif()

if(POI_MOTION_BUILD_BENCHMARKS)
  # RBF-ILC update time against the trial length N (prints rows).
  add_executable(bench_rbf_ilc test/benchmark/bench_rbf_ilc.cpp)
  target_link_libraries(bench_rbf_ilc PRIVATE poi_motion::core)
  target_compile_options(bench_rbf_ilc PRIVATE ${POI_MOTION_WARNINGS})
  set_target_properties(bench_rbf_ilc PROPERTIES INSTALL_RPATH "$ORIGIN/..")
  install(TARGETS bench_rbf_ilc RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()
