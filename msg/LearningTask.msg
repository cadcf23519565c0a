# What the trial controller is doing: published (latched, on controller/trial)
# when it begins a learning trial.  A machine driver may use it to know a trial
# is coming (our simulator starts the trial from rest, the seed's protocol).
Header header                  # stamp: the tick the trial begins at
uint64 tick                    # that tick: the first sample of the trial
uint32 trial                   # 0-based trial index j
uint32 trials                  # trials in the job
uint64 samples                 # N: samples (ticks) in the trial
string task                    # name of the reference task
