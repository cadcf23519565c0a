# The controller's state after a tick: the multi-rate Kalman filter's
# estimate and what the controller made of it (its output, not a sensor's).
Header header
uint64 tick
float64 position_m         # table position [m]
float64 velocity_m_per_s
float64 bias_m             # offset of the die from its nominal place [m]
float64[9] covariance      # row-major 3 x 3 of [p, v, b]
float64 z_hat_m            # estimated die position [m]
int32 mode                 # the seed's mode 1, 2 or 3
float64 innovation_m       # last vision innovation [m]
float64 nis                # its normalised innovation squared
uint64 measurements_received  # VisionMeasurement messages received before this tick (all fused by it)
float64 reference_m        # the die's reference r [m]
float64 feedforward_n      # the ILC feedforward [N]
float64 force_n            # the command u [N]
