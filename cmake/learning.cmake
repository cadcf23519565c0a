# Learning (seed 001): rational-basis ILC, polynomial-basis and norm-optimal
# baselines.  Included at the end of CMakeLists.txt.
