# The multi-rate Kalman filter's state after a tick.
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
