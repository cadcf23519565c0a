# 60 dies (full machine, h_vision 1 ms) whose offsets go 20, 15, ..., 0 and back in 5 um steps:
# a run long enough to kill and restart the vision node in (test/vision_restart.test,
# test/vision_respawn.test).
name: "60 dies, h_vision = 1 ms (vision restart test)"
seed: 1
simulation: {machine: full}
# The ideal camera: these tests tell a fused die from an encoder-only one by
# its SSE (well under 1 um fused, the offset's 5 um steps without); the
# faithful camera's per-die errors (2.7 um, 1 sigma) would hide the difference.
camera_errors: {profile: ideal}
dies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5, 0, 5, 10, 15, 20, 15, 10, 5]}
sensors: {h_vision_ms: 1.0}
