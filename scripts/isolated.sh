#!/usr/bin/env bash
# Runs a command in a network namespace of its own, with only the loopback
# interface (up): whatever it starts (a ROS master, roscpp nodes, whose XML-RPC
# servers listen on 0.0.0.0 whatever ROS_HOSTNAME says) is reachable from
# nowhere but that namespace, not from another host and not from the rest of
# this one.  The default of the
# scripts that start ROS processes (run_experiment.sh through run_launch.py,
# run_tests.sh around `colcon test`).
#
#   scripts/isolated.sh COMMAND [ARGS...]
#
# As root `unshare -n`, otherwise `unshare -rn` (an unprivileged user
# namespace, where the command runs as uid 0 of that namespace).  When neither
# works it exits 1 with the reason and runs nothing: it never runs the command
# unisolated by itself.  POI_MOTION_NETWORK=host runs COMMAND as it is, on this
# host's network (multi-host setups: set ROS_IP and ROS_MASTER_URI yourself;
# the nodes then listen on every interface).  The command gets
# common.sh's ROS_HOSTNAME=localhost and ROS_MASTER_URI=http://127.0.0.1:11311
# unless they are set.  To reach a running launch from outside its namespace:
# scripts/join.sh.  The implementation is run_launch.py's exec_in_network().
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
if [ $# -eq 0 ]; then
  echo "usage: scripts/isolated.sh COMMAND [ARGS...]  (POI_MOTION_NETWORK=host: no isolation)" >&2
  exit 2
fi
exec /usr/bin/python3 -c 'import sys; sys.path.insert(0, sys.argv[1]); import run_launch
run_launch.exec_in_network(sys.argv[2:])' "$POI_REPO/scripts" "$@"
