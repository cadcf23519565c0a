// ROS wrapper of the die localiser: camera frames in, die measurements out.
//
// Subscribes  camera/frame_info (poi_motion/FrameInfo) and camera/image
//             (sensor_msgs/Image mono8, image_transport), paired by header stamp
//             (the capture time); the simulator publishes the FrameInfo first,
//             but either may arrive first: the other waits in a small buffer.
//             sim/vision_release (std_msgs/UInt64, "sim" mode): the capture tick of
//             a frame whose modelled processing time has passed.
// Publishes   vision/measurement (poi_motion/VisionMeasurement), one per frame,
//             advertised only once camera/frame_info and camera/image are connected
//             (the simulator reads that publisher as "a vision node is up");
//             whatever the localiser's status: the controller acknowledges every
//             message (vision/ack), and the lock-step simulator waits for those.
//             /diagnostics (diagnostic_msgs/DiagnosticArray) every
//             ~diagnostics_every_frames frames: statuses and latency.
// Parameters  the scenario (~scenario_file, ~machine, ~seed: load_scenario_from_params);
//             ~processing_delay_mode: "sim" (default; a measurement is published
//             when the simulation releases its frame on sim/vision_release, which
//             models tau_vision and makes a run deterministic) or "wall"
//             (published as soon as it is done: the delay is the real one);
//             ~diagnostics_every_frames (int >= 0, default 100; 0 = none).
//
// position_m = roi_center_m + x_m: the same double the single-process loop
// (run_closed_loop) computes, so a lock-step ROS run reproduces it bit for bit.
//
// Threading: the callbacks lock one mutex, so a multi-threaded callback queue
// is safe (but frames are then not guaranteed to be processed in order).
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <image_transport/image_transport.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/UInt64.h>

#include <poi_motion/VisionMeasurement.h>

#include <poi_motion/FrameInfo.h>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/vision/die_localizer.hpp"

namespace poi_motion_ros {

class VisionRos {
 public:
  //! Not real-time safe.  Loads and validates the parameters, builds the
  //! localiser, advertises and subscribes.  Throws (ConfigError,
  //! std::runtime_error) with a message naming the parameter on bad input.
  VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  //! Stops the callbacks (waiting for one in progress) before the state goes.
  ~VisionRos();
  VisionRos(const VisionRos&) = delete;
  VisionRos& operator=(const VisionRos&) = delete;

  //! Frames localised and published so far.
  std::uint64_t frames_processed() const;

  //! Frames or frame infos dropped because their partner never arrived.
  std::uint64_t frames_unmatched() const;

 private:
  //! When a measurement is published: at the simulation's release, or when done.
  enum class DelayMode { kSim, kWall };

  static constexpr std::size_t kMaxWaiting = 64;  //!< frames or infos waiting for their partner
  static constexpr std::size_t kStatusCount = 5;  //!< values of poi_motion::DieStatus
  static constexpr double kAdvertisePollS = 0.005; //!< how often to check the camera connections [s]

  VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc);

  void on_advertise_poll(const ros::WallTimerEvent& ev);
  void on_frame_info(const poi_motion::FrameInfoConstPtr& info);
  void on_image(const sensor_msgs::ImageConstPtr& image);
  void on_release(const std_msgs::UInt64ConstPtr& msg);
  //! Publishes a finished measurement (sim mode: held until its release).
  void deliver(const poi_motion::VisionMeasurement::Ptr& m);
  //! Localises one frame and publishes its measurement; `arrival` is when the image arrived.
  void process(const sensor_msgs::ImageConstPtr& image, const poi_motion::FrameInfo& info,
               const ros::Time& arrival);
  void publish_diagnostics();

  ros::NodeHandle nh_;                      //!< topics
  ros::NodeHandle pnh_;                     //!< parameters
  poi_motion::DieLocalizer localizer_;      //!< owns its scratch buffers
  double h_encoder_s_ = 0.0;                //!< base period [s]
  DelayMode delay_mode_ = DelayMode::kSim;  //!< ~processing_delay_mode
  int diagnostics_every_frames_ = 100;      //!< ~diagnostics_every_frames; 0 = no diagnostics

  image_transport::ImageTransport it_;
  image_transport::Subscriber image_sub_;   //!< camera/image
  ros::Subscriber info_sub_;                //!< camera/frame_info
  ros::Subscriber release_sub_;             //!< sim/vision_release (sim mode)
  ros::Publisher measurement_pub_;          //!< vision/measurement (advertised once the camera is connected)
  ros::WallTimer advertise_timer_;
  ros::Publisher diagnostics_pub_;          //!< /diagnostics

  mutable std::mutex mutex_;                                //!< guards everything below
  std::map<ros::Time, poi_motion::FrameInfo> infos_;        //!< infos waiting for their image, by stamp
  //! Images waiting for their info, by stamp, with their arrival time (wall mode).
  std::map<ros::Time, std::pair<sensor_msgs::ImageConstPtr, ros::Time>> images_;
  //! Sim mode: finished measurements waiting for their release, by capture tick.
  std::map<std::uint64_t, poi_motion::VisionMeasurement::Ptr> finished_;
  //! Sim mode: releases that came before their frame was done (capture ticks).
  std::map<std::uint64_t, bool> released_early_;
  std::uint64_t releases_unknown_ = 0;                      //!< releases of frames this node never had
  std::uint64_t processed_ = 0;                             //!< frames published
  std::uint64_t unmatched_ = 0;                             //!< partners dropped from a full buffer
  std::uint64_t status_counts_[kStatusCount] = {};          //!< results by DieStatus, since start
  std::uint64_t window_found_ = 0;                          //!< kFound results in the current window
  std::vector<double> latency_s_;                           //!< processing times of the current window [s]
  std::vector<double> latency_scratch_s_;                   //!< for percentiles, preallocated
};

}  // namespace poi_motion_ros
