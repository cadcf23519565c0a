# Shared by the README's two commands: environment, dependencies, colcon build.
# Sourced, not run.
set -euo pipefail
# The pyenv python3 first on PATH cannot import rospy or SciPy; Debian's can.
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
POI_REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export POI_REPO
POI_JOBS=${POI_JOBS:-$(nproc)}
# Nodes and clients use the loopback address, unless ROS_HOSTNAME or ROS_IP is
# set (a multi-host setup).  That alone does not keep a run private (each
# roscpp node's XML-RPC server listens on 0.0.0.0 whatever these say): the
# scripts start ROS in a network namespace of its own (isolated.sh,
# run_launch.py), unless POI_MOTION_NETWORK=host.
if [ -z "${ROS_HOSTNAME:-}" ] && [ -z "${ROS_IP:-}" ]; then
  export ROS_HOSTNAME=localhost
fi
export ROS_MASTER_URI=${ROS_MASTER_URI:-http://127.0.0.1:11311}

poi_build() {
  bash "$POI_REPO/scripts/install_deps.sh"
  cd "$POI_REPO"
  # The workspace's base path is the repository itself; colcon keeps build/,
  # install/ and log/ beside the sources (they are git-ignored).
  MAKEFLAGS="-j$POI_JOBS" colcon build --base-paths "$POI_REPO" \
    --cmake-args -DCMAKE_BUILD_TYPE=Release
  # shellcheck disable=SC1091
  set +u; source "$POI_REPO/install/setup.sh"; set -u
}
