# 80 dies of the full machine (h_vision 1 ms) for the attack catalogue's
# camera/vision cases (test/attack_vision.test): 4 s of simulated time, paced
# to 40 s of wall time, long enough to inject ~35 cases one after the other
# and read each one's counters in /diagnostics.
name: "80 dies, full machine, h_vision = 1 ms (attack catalogue: vision)"
seed: 1
simulation: {machine: full}
dies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15]}
sensors: {h_vision_ms: 1.0}
