# A die position from the vision pipeline (the core calls the localiser's
# result DieMeasurement; the message has its own name so both can be included) (or the synthetic camera).
Header header            # stamp: capture time; frame_id: the camera frame
time release_stamp       # when the controller may use it (capture + tau_vision)
uint64 capture_tick
uint64 release_tick
int32 die                # 1-based
float64 die_nominal_m    # [m]
float64 position_m       # measured die centre in the world/die frame [m] (ROI centre + x)
float64 x_camera_m       # measured die centre in the camera (ROI) frame [m]
uint8 STATUS_FOUND=0
uint8 STATUS_NO_DIE=1
uint8 STATUS_PARTIAL_DIE=2
uint8 STATUS_SEVERAL_CANDIDATES=3
uint8 STATUS_BAD_IMAGE=4
uint8 status
float64 confidence       # [0, 1]
