# What the vision node needs to know about a camera frame; published right
# before the sensor_msgs/Image with the same header stamp (capture time).
Header header            # stamp: capture time (middle of the exposure)
uint64 capture_tick
uint64 release_tick      # capture_tick + tau_v (+ jitter): when the measurement may be used
int32 die                # 1-based die under the camera
float64 die_nominal_m    # [m]
float64 roi_center_m     # world x of the ROI centre [m] (the camera frame's origin)
