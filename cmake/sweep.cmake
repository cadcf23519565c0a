# Issue 6 (sweep): Python tools and their tests; included at the end of CMakeLists.txt.
# scripts/poi_sweep.py runs a design-space sweep on poi_run (every local core, or a Dask
# cluster); scripts/plot_sweep.py draws its heat maps.  Both use /usr/bin/python3 (the
# Debian packages python3-yaml, python3-numpy, python3-matplotlib; python3-distributed and
# python3-dask for Dask); the pyenv python3 first on PATH lacks them.

install(PROGRAMS scripts/poi_sweep.py scripts/plot_sweep.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

if(POI_MOTION_BUILD_TESTS AND CATKIN_ENABLE_TESTING)
  # A 2 x 2 sweep with 3 seeds: the table, resume, an interrupted run, a local Dask cluster,
  # a refused point, bad sweep definitions; prints the measured throughput.
  add_test(NAME test_sweep
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test/test_sweep.py $<TARGET_FILE:poi_run>)
  set_tests_properties(test_sweep PROPERTIES TIMEOUT 300)
endif()
