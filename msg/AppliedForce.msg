# The force the table simulator applied over one tick, and which command it
# came from (published only while subscribed).  Lock-step: always the command
# of the tick.  Wall clock (~lockstep false): the latest command it had when
# the tick ended; a tick whose own command had not arrived is counted missed
# and the previous command's force is held.
Header header              # stamp: the tick time k h
uint64 tick                # k
float64 force_n            # applied over [k h, (k+1) h) [N] (0 for a non-finite command)
bool have_command          # a command had arrived by then (false: 0 N before the first one)
uint64 command_tick        # the tick of the command the force came from (== tick: on time)
uint64 missed_commands     # ticks so far (this one included) that ended without their own command
