# 40 dies of the synthetic machine (2 s of simulated time; lock-step paced to
# real time, or wall-clock) for the attack catalogue's kills
# (test/attack_lifecycle.test): a node is killed once the run is going.
name: "40 dies, synthetic machine (attack catalogue: kills)"
seed: 1
simulation: {machine: synthetic}
dies: {offsets_um: [20, 15, 10, 5, 0, -5, -10, -5, 0, 5, 10, 15, 20, 15, 10, 5, 0, -5, -10, -5, 0, 5, 10, 15, 20, 15, 10, 5, 0, -5, -10, -5, 0, 5, 10, 15, 20, 15, 10, 5]}
