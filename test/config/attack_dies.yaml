# Twenty dies of the synthetic machine (offsets in [-10, 10] um) for the
# attack test (test/attack.test): 1 s of simulated time, paced to 2 s of wall
# time, long enough to inject each attack into the running loop.  The
# supervisor has its defaults.
name: "20 dies, synthetic machine (attack test)"
seed: 1
simulation: {machine: synthetic}
dies: {offsets_um: [20, 15, 10, 5, 0, -5, -10, -5, 0, 5, 10, 15, 20, 15, 10, 5, 0, -5, -10, -5]}
