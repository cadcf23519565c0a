# One finished learning trial, from the controller to the RBF-ILC node: what
# Algorithm 1 of seed 001 needs (reference and its derivatives, the applied
# feedforward, the encoder and the accelerometer), all of length N, sample k
# at t = k h.  What the controller knows: no ground truth (a simulation's is on
# sim/trial_truth).
Header header
uint32 trial               # 0-based trial index j
uint64 first_tick          # tick of sample 0 (the encoder's sequence number)
float64 h_s                # sample period [s]
string task                # name of the reference task
float64[] r_m              # reference r [m]
float64[] v_ref_m_per_s    # r' [m/s]
float64[] a_ref_m_per_s2   # r'' [m/s^2]
float64[] f_n              # applied feedforward f_j [N]
float64[] y_m              # measured encoder y [m]
float64[] acc_m_per_s2     # measured POI acceleration [m/s^2]
float64[] theta            # theta_j that produced f_j
float64 kv_n_s_per_m       # K_v of f_j [N s/m]
float64 ka_kg              # K_a of f_j [kg]
