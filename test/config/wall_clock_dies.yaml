# Eight dies of the synthetic machine (offsets as Scenario 1's, down and up
# again) for the wall-clock missed-command test (test/wall_clock_missed.test):
# 0.4 s of wall-clock run, long enough to pause the controller in.
name: "8 dies, synthetic machine (wall-clock missed-command test)"
seed: 1
simulation: {machine: synthetic}
dies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15]}
# The checker stalls the controller for 40 ms in a move; the drive's watchdog
# drops the force to 0 N after 1 ms and the table coasts, and on a loaded
# machine later commands are late too.  This test is about the simulator's
# accounting of commands, so the supervisor (which would rightly stop such a
# run: a fault, the job waiting) is off; its faults are tested in
# test_supervisor, test_supervised_loop and attack.test.
supervisor: {enabled: false}
