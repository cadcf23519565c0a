# RBF ILC for the point of interest on the flexible machine (seed 001,
# Algorithm 1, eq. 19): f = Kv r' + Ka r'' + A(theta) B(theta)^-1 r''.
# Read by poi_learn and the ROS rbf_ilc node.  The basis is section 4.3's
# n_theta = 5 set; config/flexible_learning_n9.yaml holds section 5.2's.
learning:
  method: rbf              # rbf | polynomial (B = 1, Kv and Ka only) | norm_optimal
  error: fused             # what is minimised: encoder (r - y) | fused (r - z^) | true (r - z, simulation only)
  basis:
    # xi_i(z) as coefficient lists of z^0, z^-1, ... for i = 0..n_theta; D = 1 - z^-1
    #       xi_0  theta_1  theta_2   theta_3      theta_4   theta_5
    xi_a: [[0],   [1],     [1, -1],  [1, -2, 1],  [0],      [0]]           # 0, 1, D, D^2, 0, 0
    xi_b: [[1],   [0],     [0],      [0],         [1, -1],  [1, -2, 1]]    # 1, 0, 0, 0, D, D^2
  trials: 10
  k_max: 25                # inner iterations per update (the seed: 25 in simulation)
  w_e_per_m2: 1.0          # W_e = w_e I
  w_f_per_n2: 0.0          # W_f = w_f I
  w_df_per_n2: 0.0         # W_Delta_f = w_df I
  advance_samples: 0       # feedforward time advance [samples]
  learn_kv_ka: false       # the rigid-body Kv, Ka stay the fitted model's
  iteration: gauss_newton  # gauss_newton | appendix_a (the seed's A.1-A.4: stalled at the stability
                           # boundary of B, status stopped_unstable, on 2 of 6 noise seeds here)
fusion:                    # zero-phase complementary filter (section 3.1, Appendix B)
  order: 3                 # Butterworth order of the low-pass / high-pass pair
  crossover_hz: 10.0       # below where P^y and P^z part (5 % at 35 Hz), above the accelerometer's drift
  noise_order: 2           # extra low-pass on the accelerometer
  noise_cutoff_hz: 1000.0
  drift_removal: fit_to_encoder   # none | remove_mean | fit_to_encoder
  deflection_correction: false    # true: low-pass y - (m_p / k) a (config/flexible_learning_corrected.yaml)
