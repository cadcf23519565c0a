#!/usr/bin/env bash
# The README's test command: installs what it needs, builds, runs every test.
# Exits non-zero when any test fails.
source "$(dirname "$0")/common.sh"
poi_build  # apt-get and the build stay on this host's network
cd "$POI_REPO"
# The tests (their rostest masters and nodes) run in a network namespace of
# their own: unreachable from other hosts, and no clash with a master already
# running here.  POI_MOTION_NETWORK=host: on this host's network instead.
# On a machine that cannot make a namespace (a container without them) the
# tests still run, on this host's network, after a warning that says so.
if [ "${POI_MOTION_NETWORK:-isolated}" != host ] && ! "$POI_REPO/scripts/isolated.sh" true; then
  echo "run_tests.sh: WARNING: no network namespace here (see above); the tests run on this host's network" >&2
  export POI_MOTION_NETWORK=host
fi
"$POI_REPO/scripts/isolated.sh" colcon test --base-paths "$POI_REPO" --event-handlers console_direct+ \
  --return-code-on-test-failure --ctest-args --output-on-failure
colcon test-result --all
