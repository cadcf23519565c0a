# Design-space sweep (the first seed's third contribution): how the accuracy
# degrades as the camera slows down.  Camera period h_vision x processing delay
# tau_vision, Scenario 1, synthetic machine, 50 Monte Carlo seeds per point,
# both delayed-fusion methods.
#
#   scripts/poi_sweep.py config/sweep_camera.yaml            # -> results/sweep_camera/sweep_camera.csv
#   scripts/poi_sweep.py config/sweep_camera.yaml --scheduler tcp://HOST:8786   # on a Dask cluster
#   scripts/plot_sweep.py results/sweep_camera/sweep_camera.csv --out-dir results/sweep_camera
#
# 5 x 8 x 2 = 80 points (10 of them refused: larsen with tau >= h), 50 seeds
# each, i.e. 3500 Monte Carlo runs of 5 dies: 5 s on 2 cores shared with other
# work (16 points/s).  Every point uses the same seeds 1..50 (common random
# numbers), so neighbouring cells differ by the design, not by luck; a cell's
# mean over 5 dies x 50 seeds still carries ~5 % standard error (use 1000 seeds
# to compare with the statistical floor, as test/test_floor_targets.py does).
# Run the same command again after an interruption: finished points (rows
# already in the table) are not run again.
#
# Sweep keys (every one optional except base):
#   name       title of the sweep (progress lines); default: the file's name
#   base       scenario file every point starts from, relative to this file
#   machine    synthetic | full (poi_run --machine); default: base's simulation.machine
#   seed       first Monte Carlo seed (integer >= 0); default 1
#   seeds      Monte Carlo runs per point, seeds seed .. seed+seeds-1 (1 .. 100000); default 50
#   output     the table (.csv), relative to the current directory; default
#              SWEEP.csv; --out overrides.  A .parquet beside it when pyarrow is importable.
#   timeout_s  seconds one point may take (1 .. 86400); default 600; a point
#              over it is recorded as failed and runs again next time
#   set        {scenario key: value}: overrides applied to every point
#   grid       {key: [values]}: the Cartesian product of these axes (the first
#              varies slowest).  Keys are the scenario file's own keys, dotted
#              (README.md, "Scenario files", lists each with its range), plus
#              'scenario' (values: scenario files, replacing base) and
#              'machine' (synthetic | full).  A value may be a list or a mapping
#              where the key takes one (dies.offsets_um, disturbances.slips);
#              null removes the key, so poi_run's default applies.
#   zip        {key: [values], key2: [values]} (or a list of such mappings):
#              keys that vary together, one more axis of the product; the
#              lists have equal lengths
#   exclude    [{swept key: value, ...}]: combinations left out
#
# A value poi_run refuses (e.g. fusion larsen with tau_vision >= h_vision: it
# keeps one frame in flight) is a point recorded with status 'refused' and
# poi_run's message, not a failure of the sweep.  A key that is not a scenario
# key, or a malformed sweep key, stops the sweep before any point runs.

name: camera period x processing delay, Scenario 1
base: scenario1_hv1.yaml
machine: synthetic
seed: 1
seeds: 50
output: results/sweep_camera/sweep_camera.csv

set:
  estimator.bias: augmented        # the offset state: frames are averaged

grid:
  sensors.h_vision_ms: [1, 2, 4, 8, 16]                       # camera period
  sensors.tau_vision_ms: [0.125, 0.25, 0.5, 0.875, 1, 2, 4, 8]  # processing delay (the seed: 0.875)
  estimator.fusion: [repropagate, larsen]                     # larsen: tau >= h is refused

# Other axes, for other sweeps (each line a grid entry):
#   sensors.sigma_vision_um: [0.5, 1, 3.5, 7]                 # synthetic frame noise
#   scenario: [scenario1_hv1.yaml, scenario2_hv1.yaml]        # the seed's two disturbance scenarios
#   dies.offsets_um: [[20, 15, 10, 5, 0], [0, -5, -10, -15, -20], [0, 0, 0, 0, 0]]
#   disturbances.slips: [[], [{die: 3, time_ms: 120, amount_um: 5}]]
#   estimator.bias: [augmented, threshold, threshold_literal, none]
#   estimator.gating: [true, false]
# Full machine (machine: full): the camera's noise and the localiser's sigma
# (the filter's R_v there) move together:
#   zip:
#     camera.read_noise_grey: [2, 4, 8, 16]
#     localizer.sigma_um: [0.025, 0.05, 0.1, 0.2]
