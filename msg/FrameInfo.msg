# What the camera knows about a frame it took; published right before the
# sensor_msgs/Image with the same header stamp.
Header header            # stamp: capture time (middle of the exposure)
uint64 capture_tick      # the control period the capture falls in
float64 roi_center_m     # world x of the ROI centre [m] (the camera frame's origin)
