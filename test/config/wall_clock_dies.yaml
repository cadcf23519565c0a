# Eight dies of the synthetic machine (offsets as Scenario 1's, down and up
# again) for the wall-clock missed-command test (test/wall_clock_missed.test):
# 0.4 s of wall-clock run, long enough to pause the controller in.
name: "8 dies, synthetic machine (wall-clock missed-command test)"
seed: 1
simulation: {machine: synthetic}
dies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15]}
# The checker stalls the controller for 40 ms in a move; the drive's watchdog
# drops the force to 0 N after 1 ms and the table coasts.  This test is about
# the simulator's accounting, so the supervisor's following-error windows are
# opened wide enough for the run to go on (the fault itself is tested in
# test_supervisor and test_supervised_loop).
supervisor: {following_error_max_um: 100000, encoder_following_error_max_um: 100000, velocity_max_mm_per_s: 10000}
