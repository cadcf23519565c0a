#include "poi_motion/rt/hardware_interface.hpp"

#include "poi_motion/control/poi_controller.hpp"

namespace poi_motion {

ActuatorCommand control_period(HardwareInterface& hw, PoiController& ctl, std::uint64_t k, SensorReadings& r) {
  r.tick = k;
  r.frames = 0;
  hw.read(k, r);
  for (int i = 0; i < r.frames && i < SensorReadings::kMaxFrames; ++i) {
    ctl.push_measurement(r.frame[static_cast<std::size_t>(i)].capture_s,
                         r.frame[static_cast<std::size_t>(i)].position_m);
  }
  ActuatorCommand cmd;
  cmd.tick = k;
  cmd.force_n = ctl.tick(r.encoder_m, k);
  cmd.camera_roi_m = ctl.roi_request_m();
  hw.write(cmd);
  return cmd;
}

}  // namespace poi_motion
