# Ground-truth metrics of one die (iteration), from the table simulator.
Header header
int32 die                  # 1-based
float64 offset_m           # Delta_i [m]
float64 sse_m              # |true - target| at the end of the iteration [m]
float64 mae_m              # mean |true - estimated| over the iteration [m]
float64 st_s               # settling time [s]; NaN = never settled
uint64 frames              # frames captured during the iteration
bool last                  # the last die of the run
