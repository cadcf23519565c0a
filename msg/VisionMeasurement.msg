# A die position from the vision pipeline, published when it is done (in
# lock-step simulated time: when the simulation releases it, modelling the
# processing delay).  Nothing about dies or plans: the controller knows which
# die it was placing at the capture time.
Header header            # stamp: capture time (the image's); frame_id: the camera frame
float64 x_m              # measured die centre along x in the camera frame [m] (from the optical axis)
float64 sigma_m          # its standard deviation as the localiser expects it [m]
uint8 STATUS_FOUND=0
uint8 STATUS_NO_DIE=1
uint8 STATUS_PARTIAL_DIE=2
uint8 STATUS_SEVERAL_CANDIDATES=3
uint8 STATUS_BAD_IMAGE=4
uint8 status
float64 confidence       # [0, 1]
