# Ground truth of the simulated machine at the start of tick k, before its
# force (simulation only: on sim/truth, never used by the controller).  After
# the last tick one more message gives the end state (tick = ticks run).
Header header
uint64 tick
float64 table_position_m       # true table position [m]
float64 poi_velocity_m_per_s   # true velocity of the point of interest [m/s]
int32 first_die                # 1-based index of die_position_m[0]
float64[] die_position_m       # world x of dies first_die, first_die + 1, ... (those near the camera) [m]
float64[] die_offset_m         # their true offsets from the nominal places [m]
uint64 frames_captured         # frames the camera has taken so far
bool end_of_run                # the end state after the last tick (no tick follows)
