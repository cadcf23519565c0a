# One sample of a learning trial on the flexible machine (seed 001), from the
# simulator at t = tick h: what the encoder and the accelerometer at the point
# of interest measure.  The controller answers with ForceCommand (same tick).
Header header
uint32 trial               # 0-based trial index j
uint64 tick                # sample k within the trial, 0-based
uint64 samples             # N: samples in this trial
float64 position_m         # encoder y_k [m]
float64 accel_poi_m_per_s2 # accelerometer at the POI a_k [m/s^2]
float64 z_true_m           # true POI position [m] (simulation only: the ILC's "true error" baseline)
