// The machine as the control loop sees it: read() the sensors of a control
// period, write() its command -- the shape of ros_control's RobotHW
// (hardware_interface::RobotHW::read / write), without ROS.
//
// One control period (control_period): read(k) -> the camera measurements
// that reached the loop go to the controller with their capture stamps ->
// the controller ticks on the encoder sample -> write(k) the force and where
// the camera should look next.  Implementations:
//   - SimulatedHardware (experiment/simulated_hardware.hpp): the in-process
//     simulated machine; on the full machine the camera frames are rendered
//     and located on a thread of their own.
//   - the ROS topic side (src/ros/rt_hardware_ros.*): sensor callbacks push
//     into lock-free buffers, the command leaves through a publisher thread.
// read() and write() run on the loop thread: real-time safe (no allocation,
// no lock, no log call, no blocking) and they never throw.
#pragma once

#include <array>
#include <cstdint>
#include <limits>

namespace poi_motion {

class PoiController;

//! A camera measurement as the loop receives it.
struct VisionFrame {
  double capture_s = 0.0;   //!< when the frame was exposed, on the loop's clock (tick * h) [s]
  double position_m = 0.0;  //!< the die's measured world x [m]
};

//! The sensors of one control period.
struct SensorReadings {
  static constexpr int kMaxFrames = 8;  //!< frames per period the loop takes; more are counted (frames_overflow)
  std::uint64_t tick = 0;
  double encoder_m = std::numeric_limits<double>::quiet_NaN();  //!< NaN: no sample (the estimator predicts)
  int frames = 0;
  std::array<VisionFrame, kMaxFrames> frame{};
  std::uint64_t frames_overflow = 0;  //!< frames beyond kMaxFrames in this period (dropped)
};

//! The command of one control period.
struct ActuatorCommand {
  std::uint64_t tick = 0;
  double force_n = 0.0;       //!< [N]
  double camera_roi_m = 0.0;  //!< world x the camera's ROI should be centred on at the next capture [m]
};

class HardwareInterface {
 public:
  virtual ~HardwareInterface() = default;
  //! Loop thread, real-time safe: the sensors of period k (0, 1, ... in order).
  virtual void read(std::uint64_t k, SensorReadings& out) noexcept = 0;
  //! Loop thread, real-time safe: the command of the period just read.
  virtual void write(const ActuatorCommand& cmd) noexcept = 0;
};

//! One control period on `hw`: read, push the frames, tick, write.  Real-time
//! safe (PoiController::tick is; the learning between dies is the exception
//! its header names).  Returns the command written.
ActuatorCommand control_period(HardwareInterface& hw, PoiController& ctl, std::uint64_t k, SensorReadings& scratch);

}  // namespace poi_motion
