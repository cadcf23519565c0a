# The feedforward for a trial, from the RBF-ILC node to the controller:
# f = K_v r' + K_a r'' + A(theta) B(theta)^-1 r'' (seed 001, eq. 19), applied
# from the start of trial `trial` on (the controller switches only at a trial
# boundary).
Header header
uint32 trial               # the trial it is for (j + 1)
float64[] theta            # theta_{j+1}
float64 kv_n_s_per_m       # K_v [N s/m]
float64 ka_kg              # K_a [kg]
string status              # the update's outcome (ok, halved, rejected, ...)
float64 cost_initial       # J(theta_j) of the update (dimensionless)
float64 cost_final         # J(theta_{j+1})
float64 update_s           # wall time of the update [s]
