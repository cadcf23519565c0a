# The controller's command for one control period (lock-step: answers
# EncoderSample `tick`): what a drive and a camera take, nothing else.
Header header            # stamp: the encoder sample it answers
uint64 tick              # that sample's sequence number
float64 force_n          # force to hold over the next period [N]
float64 camera_roi_m     # world x the camera should centre its ROI on for a frame at the next tick [m]
