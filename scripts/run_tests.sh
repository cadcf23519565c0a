#!/usr/bin/env bash
# The README's test command: installs what it needs, builds, runs every test.
# Exits non-zero when any test fails.
source "$(dirname "$0")/common.sh"
poi_build
cd "$POI_REPO"
colcon test --base-paths "$POI_REPO" --event-handlers console_direct+ \
  --return-code-on-test-failure --ctest-args --output-on-failure
colcon test-result --all
