# One encoder tick of the table simulator (lock-step: one per control tick).
Header header            # stamp: the tick's (simulated) time
uint64 tick              # k
float64 position_m       # encoder reading of the table [m]
float64 accel_poi_m_per_s2   # accelerometer at the point of interest [m/s^2]
int32 die                # 1-based die under the camera in this iteration
float64 die_nominal_m    # its nominal table-frame offset -(i-1) pitch [m]
bool first_tick_of_die   # the camera moved to this die at this tick
