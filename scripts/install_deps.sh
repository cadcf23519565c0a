#!/usr/bin/env bash
# Installs every Debian package poi_motion needs to build, run and test.
# Idempotent: a machine that has them all skips apt-get entirely.
set -euo pipefail
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
export DEBIAN_FRONTEND=noninteractive

PACKAGES=(
  build-essential cmake pkg-config
  catkin python3-catkin-pkg
  colcon python3-colcon-core python3-colcon-ros python3-colcon-cmake
  python3-colcon-library-path python3-colcon-parallel-executor python3-colcon-recursive-crawl
  python3-colcon-test-result python3-colcon-bash python3-colcon-package-selection
  python3-colcon-output
  libeigen3-dev libyaml-cpp-dev libopencv-dev libode-dev libmatio-dev
  libgtest-dev libbenchmark-dev
  python3-numpy python3-scipy python3-yaml python3-matplotlib python3-distributed python3-dask
  ros-base-dev libroscpp-dev python3-rospy python3-rostest librostest-dev librosbag-dev python3-rosbag
  librosbag-storage-dev libtopic-tools-dev python3-diagnostic-msgs python3-rosnode python3-std-msgs
  libnodeletlib-dev libnodelet-dev libtf2-ros-dev libcv-bridge-dev libimage-transport-dev
  ros-message-generation ros-message-runtime libstd-msgs-dev libsensor-msgs-dev libdiagnostic-msgs-dev
  libgeometry-msgs-dev libros-rosgraph-msgs-dev python3-roslaunch
  libstd-srvs-dev python3-std-srvs libactionlib-dev libactionlib-msgs-dev ros-actionlib-msgs python3-actionlib python3-actionlib-msgs python3-tf2-msgs
  python3-opencv python3-sensor-msgs
  rosbash
  rt-tests
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install_deps: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update
  $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
else
  echo "install_deps: all ${#PACKAGES[@]} Debian packages present"
fi
