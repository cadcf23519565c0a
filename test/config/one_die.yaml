# One die of Scenario 1 for the ROS pipeline test (rostest): the full machine.
name: "Scenario 1, die 1, h_vision = 1 ms (ROS pipeline test)"
seed: 1
simulation: {machine: full}
dies: {offsets_um: [20]}
sensors: {h_vision_ms: 1.0}
