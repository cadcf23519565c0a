# One accelerometer sample at the point of interest: what the sensor knows.
Header header                    # stamp: the sample time
uint64 tick                      # sample sequence number (the encoder's, when sampled together)
float64 acceleration_m_per_s2    # [m/s^2]
