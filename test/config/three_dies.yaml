# The first three dies of Scenario 1 (full machine, h_vision = 1 ms) for the ROS
# pipeline test (rostest): three dies exercise the die changes (the offset
# re-opened, ILC learning between dies) in a tick-by-tick comparison with poi_run.
name: "Scenario 1, dies 1-3, h_vision = 1 ms (ROS pipeline test)"
seed: 1
simulation: {machine: full}
dies: {offsets_um: [20, 15, 10]}
sensors: {h_vision_ms: 1.0}
