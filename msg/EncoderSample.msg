# One encoder sample: what the encoder knows and nothing else.  The machine
# (our simulator, or a user's drive) publishes one per control period.
Header header            # stamp: the sample time; frame_id: the axis
uint64 tick              # sample sequence number k (consecutive; a gap is a lost sample)
float64 position_m       # encoder reading of the table [m]
