# Scenario 1 of the first seed (Jugade et al., section VII), h_vision = 8 ms.
# Every key names its unit; README.md lists each key with its range.
name: "Scenario 1, h_vision = 8 ms"
seed: 1                       # Monte Carlo runs use seed, seed+1, ...

simulation:
  machine: synthetic          # synthetic: exact model + N(0, sigma_vision^2) frames;
                              # full: ODE table + rendered frames + die localiser
                              # (poi_run --machine full overrides this key)
                              # The camera: no camera_errors section, so the machine's own:
                              # the synthetic machine's is ideal (its white frames), the full
                              # machine's the faithful profile with the filter modelled on it
                              # (estimator.camera_model auto; poi_run --camera ideal for issue 3's)

dies:
  offsets_um: [20, 15, 10, 5, 0]   # Delta_i: die i sits at -(i-1)*pitch + Delta_i
  pitch_um: 220               # 200 um die + 20 um gap
  target_um: 220              # where the die under the camera must end
  iteration_ms: 50            # one die per iteration

sensors:
  h_encoder_ms: 0.125         # 8 kHz encoder, the base period
  h_vision_ms: 8
  tau_vision_ms: 0.875        # vision processing delay (tau_v = 7 samples)
  tau_vision_jitter_ms: 0     # extra delay, uniform in [0, jitter], per frame
  sigma_encoder_nm: 5         # seed's encoder noise
  encoder_resolution_nm: 0    # quantisation step; 0 = none
  # sigma_vision_um: 3.5      # the seed's vision noise, independent per frame (the default; on the
                              # full machine it is added to the image only when given here)
  frame_drop_probability: 0
  outlier_probability: 0      # the localiser reports a neighbouring die (+-pitch; full machine: the
                              # camera's window lands a pitch off)
  accelerometer_noise_ug_per_sqrt_hz: 20   # accelerometer at the POI (recorded)

disturbances:
  slips: []                   # e.g. [{die: 3, time_ms: 120, amount_um: 5}]
  drift_um_per_s: 0           # every die's offset drifts slowly
  vibration_amplitude_um: 0   # vibration of the point of interest
  vibration_frequency_hz: 0

plant:
  # The seed gives no numbers.  A light wafer-table axis: 4 kg moving mass
  # and 40 N s/m viscous damping (a 0.1 s mechanical time constant).  The
  # 220 um move below needs about 32 N peak.
  mass_kg: 4.0
  damping_n_s_per_m: 40.0
  force_noise_n: 0.02         # eq. 17's sigma: process force noise [N]

table:                        # full machine: the ODE table (mass and damping from plant)
  substeps: 8                 # ODE steps per encoder period
  coulomb_friction_n: 0
  flexible: false             # POI body on a spring-damper (seed 001); resonance
  poi_mass_kg: 0.5            #   sqrt(k (1/m_t + 1/m_p))/(2 pi) = 337.6 Hz with these values,
  poi_stiffness_n_per_m: 2.0e6  # anti-resonance sqrt(k/m_p)/(2 pi) = 318 Hz
  poi_damping_n_s_per_m: 20

camera:                       # full machine: a fair camera (issue 3); change a default
  width_px: 256               # only with the reason beside it
  height_px: 256
  pixel_um: 3.5
  die_size_um: 200
  background_grey: 50
  die_grey: 200               # contrast 150 grey levels
  optics_blur_sigma_px: 1.0
  exposure_us: 50
  illumination_falloff: 0.10
  illumination_gradient: 0.05
  read_noise_grey: 4
  electrons_per_grey: 4       # shot noise

localizer:                    # full machine: Canny -> Hough -> vertical edges -> centre
  subpixel: true
  sigma_um: 0.05              # its accuracy on this camera (bench_vision: 0.043 um std, 0.0004 um bias): the filter's R_v

estimator:
  fusion: repropagate         # repropagate | larsen
  bias: augmented             # augmented | threshold | threshold_literal | none
  gating: true
  gate_probability: 0.9999    # chi-square(1) gate, 3.9 sigma
  initial_position_sigma_um: 1
  initial_velocity_sigma_mm_per_s: 1
  initial_bias_sigma_um: 25   # first die: its offset is unknown until a frame arrives
  die_change_sigma_um: 25     # re-open of the offset when the camera moves on
  bias_random_walk_um_per_sqrt_s: 0
  slip_detection: true        # CUSUM on the vision innovations
  cusum_drift: 0.5
  cusum_threshold: 9          # 1000 seeds, 5 % outliers: 0.3 % of runs raise a false alarm (poi_slip_study)
  cusum_clip: 3
  slip_reopen_sigma_um: 10
  slip_max_um: 50             # an innovation beyond this is another die, no slip

controller:
  # PID of eq. 20 on e = z_hat - r: about 200 Hz crossover on the 4 kg mass
  # with ~45 deg phase margin after the sample delay and the filters.
  kp_n_per_m: 2.16e6
  ki_n_per_m_s: 2.7e8
  kd_n_s_per_m: 4725
  derivative_cutoff_hz: 2000
  integral_limit_n: 20
  force_limit_n: 200

trajectory:
  # 220 um in 11.5 ms: acceleration-limited, velocity limit not reached.
  v_max_mm_per_s: 40
  a_max_m_per_s2: 8
  j_max_m_per_s3: 8000

ilc:
  enabled: true               # basis-function ILC between iterations (eq. 22-28)
  reg_jerk: 1.0e-3            # relative W_dtheta per basis function
  reg_acceleration: 1.0e-6
  reg_velocity: 1.0e-6
  reg_position: 1.0
  reg_offset: 1.0
  learn_coulomb: false        # k_C = 0 as in the seed
  initial_from_model: true    # theta_0 = [0, m, c_v, 0, 0, 0] from the plant model; false: 0

seed_table1:                  # the seed's Table I for this setting (single runs)
  sse_um: [0.296, 1.249, 0.653, 0.177, 0.892]
  mae_um: [1.639, 2.971, 2.171, 2.154, 1.839]
  st_ms: [30.63, 45.38, 35.13, 28.13, 35.50]
