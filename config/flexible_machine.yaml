# The flexible simulated machine of seed 001 (a wirebonder's bond head: the
# point of interest z sits on a spring-damper on the table the encoder y
# measures), its encoder PID, its sensors, the two reference tasks and the FRF
# experiment.  Read by load_flexible_setup (include/poi_motion/experiment/
# flexible_trial.hpp) and poi_identify --config.  Every key names its unit;
# a missing key takes the default shown here; an unknown key is an error.

seed: 1                          # sensor noise seed (std::mt19937_64)
h_ms: 0.125                      # sample period of the loop and the sensors (8 kHz)

# Two-mass ODE table: resonance sqrt(k (1/m_t + 1/m_p)) / 2 pi = 168.8 Hz,
# encoder anti-resonance sqrt(k / m_p) / 2 pi = 159.2 Hz, modal damping 2.1 %.
table:
  mass_kg: 4.0                   # table body m_t (the encoder's)
  damping_n_s_per_m: 40.0        # table to world c_t
  coulomb_friction_n: 0.0        # Coulomb friction on the table slider
  poi_mass_kg: 0.5               # point-of-interest body m_p
  poi_stiffness_n_per_m: 5.0e5   # coupling spring k
  poi_damping_n_s_per_m: 20.0    # coupling damper c
  substeps: 8                    # ODE steps per period

# PID on the encoder, u = C (r - y) + f.  Lead around a 40 Hz crossover on the
# 4.5 kg rigid body: crossover 38.5 Hz, phase margin 52.2 deg, gain margin
# 34.1 dB at 510 Hz, max |S| 1.32 (loop_margins on the exact discrete P^y).
controller:
  kp_n_per_m: 9.5e4
  ki_n_per_m_s: 3.0e6
  kd_n_s_per_m: 1000.0
  derivative_tau_ms: 1.3         # derivative low-pass time constant
  integral_limit_n: 1.0e9        # |ki * integral| clamp
  output_min_n: -1.0e9
  output_max_n: 1.0e9

sensors:
  sigma_encoder_nm: 5.0          # encoder white noise
  encoder_resolution_nm: 0.0     # encoder quantisation step, 0 = none
  sigma_accelerometer_m_per_s2: 0.01   # accelerometer white noise at the POI (~1 mg RMS over 4 kHz)

# Reference tasks: jerk-limited rest-to-rest moves, each followed by a dwell,
# concatenated after a lead-in at rest (seed 001, Fig. 5).
tasks:
  default:
    name: four_moves
    start_mm: 0.0
    lead_in_ms: 20.0
    moves:
      - {distance_mm: 2.0, v_max_m_per_s: 0.25, a_max_m_per_s2: 10.0, j_max_m_per_s3: 1.0e4, dwell_ms: 50.0}
      - {distance_mm: -0.5, v_max_m_per_s: 0.25, a_max_m_per_s2: 25.0, j_max_m_per_s3: 2.5e4, dwell_ms: 50.0}
      - {distance_mm: 5.0, v_max_m_per_s: 0.25, a_max_m_per_s2: 5.0, j_max_m_per_s3: 5.0e3, dwell_ms: 50.0}
      - {distance_mm: -1.0, v_max_m_per_s: 0.25, a_max_m_per_s2: 40.0, j_max_m_per_s3: 4.0e4, dwell_ms: 50.0}
  second:                        # a different task, for task-flexibility tests
    name: three_moves
    start_mm: 0.0
    lead_in_ms: 15.0
    moves:
      - {distance_mm: 3.0, v_max_m_per_s: 0.3, a_max_m_per_s2: 20.0, j_max_m_per_s3: 3.0e4, dwell_ms: 40.0}
      - {distance_mm: -4.5, v_max_m_per_s: 0.3, a_max_m_per_s2: 8.0, j_max_m_per_s3: 1.6e4, dwell_ms: 60.0}
      - {distance_mm: 1.5, v_max_m_per_s: 0.3, a_max_m_per_s2: 30.0, j_max_m_per_s3: 6.0e4, dwell_ms: 45.0}

# FRF experiment (poi_identify): random-phase multisine, flat spectrum,
# injected as an input disturbance in the closed loop (r = 0).
identification:
  period_samples: 4000           # one period (0.5 s, 2 Hz resolution)
  f_min_hz: 2.0
  f_max_hz: 1000.0
  lines_per_decade: 60           # quasi-logarithmic line selection; 0 = every line in the band
  rms_n: 5.0                     # RMS of the excitation
  seed: 1                        # random phases
  transient_periods: 2           # discarded
  periods: 16                    # averaged
