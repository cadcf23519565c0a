# Per-trial errors of a learning run (simulation only: on sim/learning_summary,
# from the learning evaluator, which pairs the controller's trial/data with the
# simulator's sim/trial_truth): the seed-001 figures of merit.
Header header
uint32 trial               # 0-based trial index j
uint64 samples             # N
float64 ez_true_2norm_m    # ||r - z_true||_2 [m]
float64 ez_true_peak_m     # max |r - z_true| [m]
float64 ey_2norm_m         # ||r - y||_2 [m] (measured encoder)
float64 ey_peak_m          # max |r - y| [m]
bool last                  # the last trial of the run
