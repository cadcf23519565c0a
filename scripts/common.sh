# Shared by the README's two commands: environment, dependencies, colcon build.
# Sourced, not run.
set -euo pipefail
# The pyenv python3 first on PATH cannot import rospy or SciPy; Debian's can.
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
POI_REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export POI_REPO
POI_JOBS=${POI_JOBS:-$(nproc)}
# The ROS master and every node listen on the loopback address only.
export ROS_HOSTNAME=${ROS_HOSTNAME:-localhost}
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
