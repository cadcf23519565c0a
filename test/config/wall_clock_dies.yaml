# Eight dies of the synthetic machine (offsets as Scenario 1's, down and up
# again) for the wall-clock missed-command test (test/wall_clock_missed.test):
# 0.4 s of wall-clock run, long enough to pause the controller in.
name: "8 dies, synthetic machine (wall-clock missed-command test)"
seed: 1
simulation: {machine: synthetic}
dies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15]}
