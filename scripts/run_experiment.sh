#!/usr/bin/env bash
# The README's experiment command: installs what it needs, builds, runs a
# scenario (Scenario 1 at h_vision = 1 ms by default) in the single-process
# closed loop with the paper-faithful and encoder-only estimators beside ours,
# then on the synthetic and the full simulated machine side by side, over 200
# Monte Carlo seeds each, and writes the report to results/<scenario>/.
#   scripts/run_experiment.sh [config/scenarioN_hvM.yaml] [extra poi_run options]
source "$(dirname "$0")/common.sh"
scenario=${1:-$POI_REPO/config/scenario1_hv1.yaml}
shift || true
poi_build
name=$(basename "$scenario" .yaml)
out="$POI_REPO/results/$name"
mkdir -p "$out"
run="$POI_REPO/install/poi_motion/lib/poi_motion/poi_run"
"$run" "$scenario" --compare --seeds 200 --csv "$out/series.csv" "$@" | tee "$out/table.txt"
"$run" "$scenario" --compare --seeds 200 --json "$@" > "$out/metrics.json"
# The same scenario on the synthetic and on the full simulated machine.
"$run" "$scenario" --machine both --seeds 200 --csv "$out/series_full.csv" "$@" | tee "$out/machines.txt"
"$run" "$scenario" --machine both --seeds 200 --json "$@" > "$out/machines.json"
# The full machine's default camera is the faithful one; issue 3's fair camera beside it.
"$run" "$scenario" --machine full --camera ideal --seeds 200 "$@" | tee "$out/full_ideal.txt"
# The estimators under the faithful camera with the oracle's floor (issue 14);
# one run's vision error by source and its estimate, for the report.
"$POI_REPO/install/poi_motion/lib/poi_motion/poi_camera_study" "$scenario" --seeds 200 \
  --sources-csv "$out/camera_sources.csv" --csv "$out/series_faithful.csv" | tee "$out/camera_study.txt"
# The same scenario through ROS: nodelets in one manager, lock-step simulated
# time; gives the full machine's single run above, number for number.
mkdir -p "$out/ros"
# run_launch.py fails the script when a node crashed or the run stopped short
# (roslaunch itself exits 0 then), and runs roslaunch in a network namespace of
# its own (POI_MOTION_NETWORK=host: on this host's network; scripts/join.sh
# reaches the running launch).
"$POI_REPO/scripts/run_launch.py" --log "$out/ros/launch.log" --expect "$out/ros/table.txt" -- \
  -p 11311 poi_motion experiment.launch scenario:="$scenario" report:="$out/ros" record:=true
echo
echo "ROS run (roslaunch poi_motion experiment.launch, nodelets, lock-step; log in $out/ros/launch.log):"
cat "$out/ros/table.txt"
grep -o "recorder: .* closed, [0-9]* messages:.*" "$out/ros/launch.log" | sed 's/\x1b\[[0-9;]*m//g' || true
# Seed 001's learning trials on the flexible machine (Fig. 7, task flexibility, baselines).
(cd "$POI_REPO" && "$POI_REPO/install/poi_motion/lib/poi_motion/poi_learn" --trials 8 --quiet --out "$out/learning" \
  > "$out/learning.txt")
echo
sed -n '/last trial, true point-of-interest error/,/fused vs true/p' "$out/learning.txt"
echo
echo "report: $out/table.txt (estimators, per-die tables), $out/machines.txt (synthetic vs full machine),"
echo "        $out/full_ideal.txt (the full machine with the ideal camera),"
echo "        $out/ros/table.txt, $out/ros/trial_summary.csv, $out/ros/run.bag (the ROS run),"
echo "        $out/metrics.json, $out/machines.json, $out/series.csv, $out/series_full.csv (time series, SI units),"
echo "        $out/learning.txt, $out/learning/ (seed 001 learning trials: CSV, theta, learning.mat)"
echo "        $out/camera_study.txt, $out/camera_sources.csv, $out/series_faithful.csv (the faithful camera)"
# Figures (the seed's Fig. 7-9, estimator diagnostics, learning curves), report.md,
# a self-contained report.html and series.mat; its last line says where it is.
/usr/bin/python3 "$POI_REPO/install/poi_motion/lib/poi_motion/poi_report.py" "$out" --scenario "$scenario" \
  --learning "$out/learning"
