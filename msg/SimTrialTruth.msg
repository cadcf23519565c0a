# Ground truth of one learning trial on the simulated flexible machine
# (simulation only: on sim/trial_truth, never used by the controller; the
# learning evaluator and an RBF-ILC node minimising the true error read it).
Header header                  # stamp: the trial's first tick
uint32 trial                   # 0-based trial index j (the controller's, from controller/trial)
uint64 first_tick              # tick of z_true_m[0]
float64[] z_true_m             # true position of the point of interest at each tick of the trial [m]
