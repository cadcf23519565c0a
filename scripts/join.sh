#!/usr/bin/env bash
# Runs a command inside the network namespace of a running launch (one that
# scripts/isolated.sh or run_launch.py started, isolated by default), where
# its master and nodes are reachable: rostopic, rosnode, send_job.py, a
# machine driver such as example_machine_driver.py, a second roslaunch.
#
#   scripts/join.sh [PID] COMMAND [ARGS...]
#
# PID: any process of the launch (roslaunch's, say).  Without it, the one
# roslaunch running in a network namespace other than this shell's is taken
# (several: they are listed, give a PID).  As root this is
# `nsenter --net=/proc/PID/ns/net COMMAND`; otherwise the launch's user
# namespace is entered too (`nsenter -t PID -U -n --preserve-credentials`),
# which works for a namespace the same user made with `unshare -rn`.  The
# command gets ROS_HOSTNAME=localhost and ROS_MASTER_URI=http://127.0.0.1:11311
# unless they are set (a launch started with another -p port needs its own
# ROS_MASTER_URI).  Example, with `bash scripts/run_experiment.sh` running:
#   scripts/join.sh rostopic echo -n 1 /sim/trial_summary
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
if [ $# -eq 0 ]; then
  echo "usage: scripts/join.sh [PID] COMMAND [ARGS...]" >&2
  exit 2
fi
if [[ $1 =~ ^[0-9]+$ ]]; then
  pid=$1
  shift
  [ $# -gt 0 ] || { echo "join: no command after the PID" >&2; exit 2; }
else
  self_ns=$(readlink /proc/self/ns/net)
  declare -A seen=()
  found=()
  # In pid order, so that a launch is found by its roslaunch, not by a fork of it.
  for p in $(ls /proc | grep -E '^[0-9]+$' | sort -n); do
    ns=$(readlink "/proc/$p/ns/net" 2>/dev/null) || continue
    [ "$ns" != "$self_ns" ] && [ -z "${seen[$ns]:-}" ] || continue
    cmdline=$(tr '\0' ' ' < "/proc/$p/cmdline" 2>/dev/null) || continue
    case " $cmdline" in
      *" roslaunch "* | */roslaunch\ *) seen[$ns]=1; found+=("$p") ;;
    esac
  done
  if [ ${#found[@]} -eq 0 ]; then
    echo "join: no roslaunch runs in another network namespace; give the PID of a process of the launch" >&2
    exit 1
  fi
  if [ ${#found[@]} -gt 1 ]; then
    echo "join: roslaunch runs in ${#found[@]} network namespaces; give the PID of one:" >&2
    for p in "${found[@]}"; do
      echo "  $p $(readlink "/proc/$p/ns/net") $(tr '\0' ' ' < "/proc/$p/cmdline" | cut -c1-150)" >&2
    done
    exit 1
  fi
  pid=${found[0]}
fi
[ -d "/proc/$pid" ] || { echo "join: no process $pid" >&2; exit 1; }
if ! readlink "/proc/$pid/ns/net" > /dev/null 2>&1; then
  echo "join: cannot open the network namespace of process $pid (another user's: join as that user or root)" >&2
  exit 1
fi
if [ "$(id -u)" -eq 0 ]; then
  exec nsenter --net="/proc/$pid/ns/net" -- "$@"
fi
exec nsenter --target "$pid" --user --net --preserve-credentials -- "$@"
