# The controller's command for one tick (lock-step: answers EncoderSample tick).
Header header
uint64 tick
float64 force_n                  # to hold over the next period [N]
float64 camera_roi_m             # world x the camera should centre its ROI on for a frame at the next tick [m]
float64 z_hat_m                  # estimated die position [m]
float64 r_m                      # die reference [m]
uint64 measurements_received     # VisionMeasurement messages received so far
