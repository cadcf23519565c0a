# Flexible machine trials and frequency-response identification (seed 001).
# Included at the end of CMakeLists.txt.

# FRF experiment on the default flexible machine, fit, models file and CSV.
add_executable(poi_identify src/apps/poi_identify.cpp)
target_link_libraries(poi_identify PRIVATE poi_motion::sim)
target_compile_options(poi_identify PRIVATE ${POI_MOTION_WARNINGS})
set_target_properties(poi_identify PROPERTIES INSTALL_RPATH "$ORIGIN/..")
install(TARGETS poi_identify RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(PROGRAMS scripts/plot_frf.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  poi_add_gtest(test_flexible_trial test/test_flexible_trial.cpp)
endif()
