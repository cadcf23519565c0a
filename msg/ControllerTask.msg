# What the controller is doing: published when it begins a die of its job.
Header header                  # stamp: the tick the die begins at
uint64 tick                    # that tick
uint32 die                     # 1-based index of the die in the job
uint32 dies                    # dies in the job
float64 die_nominal_m          # the die's nominal table-frame offset [m]
float64 target_m               # where the die must end [m]
float64 iteration_s            # the iteration it gets [s]
