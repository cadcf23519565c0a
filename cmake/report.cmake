# Issue 6 (report): Python tools and their tests; included at the end of CMakeLists.txt.
# scripts/poi_report.py: figures (the seed's Fig. 7-9, estimator diagnostics,
# learning curves), report.md / report.html and series.mat of a results folder.
install(PROGRAMS scripts/poi_report.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  # /usr/bin/python3 has NumPy, SciPy, PyYAML and Matplotlib; the pyenv python3 first on PATH does not.
  add_test(NAME test_report
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_report.py
            $<TARGET_FILE:poi_run> ${CMAKE_CURRENT_SOURCE_DIR}/config)
endif()
