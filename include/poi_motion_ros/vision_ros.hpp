// ROS wrapper of the die localiser: camera frames in, die measurements out.
//
// Subscribes  camera/image (sensor_msgs/Image mono8) with camera/camera_info
//             (sensor_msgs/CameraInfo) through an image_transport
//             CameraSubscriber: the image stamp is the middle of the exposure,
//             CameraInfo.width is the sensor's width and CameraInfo.roi the
//             window the image is (roi.width 0: the whole sensor);
//             sim/vision_release (std_msgs/Time, "sim" mode): the capture stamp
//             of a frame whose modelled processing time has passed.
// Publishes   vision/measurement (poi_motion/VisionMeasurement), one per frame:
//             x in the camera frame (from the optical axis, the sensor's centre)
//             = (roi.x_offset + roi.width / 2 - width / 2) pixel + x in the ROI,
//             its sigma (the localiser's), status and confidence; advertised only
//             once camera/image has a publisher (the lock-step simulator reads
//             this publisher as "a vision node is up"); whatever the localiser's
//             status: the controller acknowledges every message (vision/ack).
//             /diagnostics (diagnostic_msgs/DiagnosticArray) every
//             ~diagnostics_every_frames frames: statuses and latency.
// Parameters  the scenario (~scenario_file, ~machine, ~seed: load_scenario_from_params):
//             the localiser and the object-side pixel size (camera.pixel_um: a
//             calibration), and localizer.sigma_um (the sigma reported);
//             ~processing_delay_mode: "sim" (default; a measurement is published
//             when the simulation releases its frame on sim/vision_release, which
//             models tau_vision and makes a run deterministic) or "wall"
//             (published as soon as it is done: the delay is the real one);
//             ~diagnostics_every_frames (int >= 0, default 100; 0 = none).
//
// x_m is the same double the single-process loop (run_closed_loop) computes
// as roi_center + x - camera x, so a lock-step ROS run reproduces it bit for bit.
//
// Threading: the callbacks lock one mutex, so a multi-threaded callback queue
// is safe (but frames are then not guaranteed to be processed in order).
#pragma once

#include <atomic>

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <image_transport/image_transport.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Time.h>

#include <poi_motion/VisionMeasurement.h>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/vision/die_localizer.hpp"

namespace poi_motion_ros {

class VisionRos {
 public:
  //! Not real-time safe.  Loads and validates the parameters, builds the
  //! localiser, subscribes.  Throws (ConfigError, std::runtime_error) with a
  //! message naming the parameter on bad input.
  VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~VisionRos();

  //! Frames localised so far.
  std::uint64_t frames_processed() const;
  //! Frames or releases dropped (no measurement publisher yet, or a full buffer).
  std::uint64_t frames_unmatched() const;

 private:
  //! When a measurement is published: at the simulation's release, or when done.
  enum class DelayMode { kSim, kWall };

  static constexpr std::size_t kMaxWaiting = 64;  //!< measurements or releases waiting for their partner
  static constexpr std::size_t kStatusCount = 5;  //!< values of poi_motion::DieStatus
  static constexpr double kAdvertisePollS = 0.005; //!< how often to check the camera connection [s]

  VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc);

  void on_advertise_poll(const ros::WallTimerEvent& ev);
  void on_image(const sensor_msgs::ImageConstPtr& image, const sensor_msgs::CameraInfoConstPtr& info);
  void on_release(const std_msgs::TimeConstPtr& msg);
  //! Publishes a finished measurement (sim mode: held until its release).
  void deliver(const poi_motion::VisionMeasurement::Ptr& m);
  void publish_diagnostics();

  ros::NodeHandle nh_;                      //!< topics
  ros::NodeHandle pnh_;                     //!< parameters
  poi_motion::DieLocalizer localizer_;      //!< owns its scratch buffers
  double pixel_m_ = 0.0;                    //!< object-side pixel size [m] (calibration)
  double sigma_m_ = 0.0;                    //!< the sigma reported with each measurement [m]
  DelayMode delay_mode_ = DelayMode::kSim;  //!< ~processing_delay_mode
  int diagnostics_every_frames_ = 100;      //!< ~diagnostics_every_frames; 0 = no diagnostics

  image_transport::ImageTransport it_;
  image_transport::CameraSubscriber camera_sub_;  //!< camera/image + camera/camera_info
  ros::Subscriber release_sub_;             //!< sim/vision_release (sim mode)
  ros::Publisher measurement_pub_;          //!< vision/measurement (advertised once the camera is connected)
  ros::WallTimer advertise_timer_;
  ros::Publisher diagnostics_pub_;          //!< /diagnostics

  mutable std::mutex mutex_;                                //!< guards everything below
  //! Sim mode: finished measurements waiting for their release, by capture stamp.
  std::map<ros::Time, poi_motion::VisionMeasurement::Ptr> finished_;
  //! Sim mode: releases that came before their frame was done (capture stamps).
  std::map<ros::Time, bool> released_early_;
  std::uint64_t releases_unknown_ = 0;                      //!< releases of frames this node never had
  std::uint64_t processed_ = 0;                             //!< frames localised
  std::uint64_t unmatched_ = 0;                             //!< measurements dropped (see frames_unmatched)
  std::uint64_t bad_info_ = 0;                              //!< frames whose CameraInfo does not fit the image
  std::uint64_t status_counts_[kStatusCount] = {};          //!< results by DieStatus, since start
  std::uint64_t window_found_ = 0;                          //!< kFound results in the current window
  std::vector<double> latency_s_;                           //!< processing times of the current window [s]
  std::vector<double> latency_scratch_s_;                   //!< for percentiles, preallocated
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
