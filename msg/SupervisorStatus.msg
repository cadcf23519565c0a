# The controller's supervisor (control/supervisor.hpp): published (latched, on
# controller/supervisor) at every change of state.  A fault holds the job until
# the controller/reset_fault service (std_srvs/Trigger) succeeds.
Header header                  # stamp: the tick of the change
uint8 OK = 0                   # every check passes
uint8 DEGRADED = 1             # running, something needs attention (reason)
uint8 FAULT = 2                # a limit broke: latched, the safe stop runs
uint8 STOPPED = 3              # the safe stop is complete; waiting for a reset
uint8 state
string reason                  # why (the fault, or the first degradation); "none" in OK
float64 value                  # the offending value (SI units of the limit)
float64 limit                  # the limit it broke
string safe_stop               # "hold" or "ramp": what the safe stop does
uint64 transitions             # changes of state so far
uint64 learning_skipped        # iterations not learned from (fault, inconsistent estimator, gated frames)
