// ROS wrapper of the die localiser: camera frames in, die measurements out.
//
// Subscribes  camera/image (sensor_msgs/Image mono8) and camera/camera_info
//             (sensor_msgs/CameraInfo), paired by their stamp (exact): the image
//             stamp is the middle of the exposure, CameraInfo.width the sensor's
//             width and CameraInfo.roi the window the image is (roi.width 0: the
//             whole sensor);
//             sim/vision_release (std_msgs/Time, "sim" mode): the capture stamp
//             of a frame whose modelled processing time has passed.
// Publishes   vision/measurement (poi_motion/VisionMeasurement), one per frame
//             it accepts: x in the camera frame (from the optical axis, the
//             sensor's centre) = (roi.x_offset + roi.width / 2 - width / 2) pixel
//             + x in the ROI, its sigma (the localiser's), status and confidence;
//             advertised only once camera/image has a publisher (the lock-step
//             simulator reads this publisher as "a vision node is up"); whatever
//             the localiser's status: the controller acknowledges every message
//             (vision/ack).
//             /diagnostics (diagnostic_msgs/DiagnosticArray) every
//             ~diagnostics_every_frames frames: statuses, latency, and a counter
//             per kind of refused input.
// Parameters  the scenario (~scenario_file, ~machine, ~seed: load_scenario_from_params):
//             the localiser and the object-side pixel size (camera.pixel_um: a
//             calibration), and localizer.sigma_um (the sigma reported);
//             ~processing_delay_mode: "sim" (default; a measurement is published
//             when the simulation releases its frame on sim/vision_release, which
//             models tau_vision and makes a run deterministic) or "wall"
//             (published as soon as it is done: the delay is the real one);
//             ~diagnostics_every_frames (int >= 0, default 100; 0 = none);
//             ~max_future_stamp_s (s, [0, 3600], default 0.1): how far ahead of
//             this node's clock an image or a release may be stamped (the clock
//             of a lock-step run comes a tick after the frame).
//
// Checked at the boundary (a refused frame is counted, warned about once a
// second naming the field, its value and the accepted range, and gets no
// measurement: in lock-step the simulator writes it off after ack_timeout_s):
// - the image: encoding mono8; width and height in [1, kMaxSidePx]; step in
//   [width, kMaxSidePx]; data exactly step * height bytes;
// - its camera_info: sensor width and height in [1, kMaxSidePx]; binning 0 or 1
//   (0 is 1 by the CameraInfo definition; a binned image is not supported);
//   the ROI on the sensor and the size of the image (roi 0: the whole sensor);
//   D, K, R, P finite; the same frame_id as the image when both have one;
// - the stamp: not more than ~max_future_stamp_s ahead of the clock, and after
//   the last accepted frame's (a duplicate, a zero or an older stamp is refused;
//   frames come in stamp order; when the clock itself goes back, a new run
//   began and the history is forgotten);
// - a release: not for a capture in the future (release before capture); a
//   release of a frame older than the last accepted one that no measurement
//   waits for is unknown at once; a release that comes before its frame was
//   done waits for it, at most kMaxWaiting of them.
// Everything that waits is bounded and drops the oldest, counted: images
// waiting for their camera_info and back (kMaxUnpaired), measurements waiting
// for their release and early releases (kMaxWaiting); a measurement older
// than a release is never released (releases come in capture order) and is
// dropped at once.  The subscriber queues (roscpp's: 100 images, 100
// camera_infos, 1000 releases) drop the oldest too; roscpp's count of those
// drops is read from its bus statistics (this node's XML-RPC getBusStats,
// twice a second) and reported.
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
  //! Measurements dropped (no measurement publisher yet, never released, or a full buffer).
  std::uint64_t frames_unmatched() const;

 private:
  //! When a measurement is published: at the simulation's release, or when done.
  enum class DelayMode { kSim, kWall };

  static constexpr std::size_t kMaxWaiting = 64;  //!< measurements or releases waiting for their partner
  static constexpr std::size_t kStatusCount = 5;  //!< values of poi_motion::DieStatus
  static constexpr double kAdvertisePollS = 0.005; //!< how often to check the camera connection [s]
  static constexpr double kBusStatsS = 0.5;        //!< how often roscpp's queue drops are read [s] (wall)
  static constexpr std::size_t kMaxUnpaired = 8;   //!< images (camera_infos) waiting for their camera_info (image)
  static constexpr std::uint32_t kMaxSidePx = 16384;  //!< largest image or sensor side, and image step, accepted [px]

  //! Why an image was refused (the index of its counter).
  enum Refusal : std::size_t { kEncoding, kSize, kInfo, kStampFuture, kStampOld, kUnreadable, kRefusalCount };

  VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc);

  void on_advertise_poll(const ros::WallTimerEvent& ev);
  void on_image(const sensor_msgs::ImageConstPtr& image);
  void on_info(const sensor_msgs::CameraInfoConstPtr& info);
  void on_release(const std_msgs::TimeConstPtr& msg);
  //! A paired image: checked, localised, delivered (mutex_ held).
  void process(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo& info);
  //! Why the pair cannot be used (kRefusalCount: it can); *why: field, value and range.
  Refusal check(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo& info, std::string* why);
  //! Reads roscpp's counts of what its subscriber queues dropped (bus_drops_).
  void on_bus_stats(const ros::WallTimerEvent& ev);
  //! Messages roscpp's subscriber queue of `topic` dropped in this process, as last read.
  std::uint64_t subscriber_drops(const std::string& topic) const;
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
  double max_future_stamp_s_ = 0.1;         //!< ~max_future_stamp_s
  image_transport::Subscriber image_sub_;   //!< camera/image
  ros::Subscriber info_sub_;                //!< camera/camera_info
  ros::Subscriber release_sub_;             //!< sim/vision_release (sim mode)
  ros::Publisher measurement_pub_;          //!< vision/measurement (advertised once the camera is connected)
  ros::WallTimer advertise_timer_;
  ros::WallTimer bus_stats_timer_;          //!< on_bus_stats
  ros::Publisher diagnostics_pub_;          //!< /diagnostics

  mutable std::mutex mutex_;                                //!< guards everything below
  //! Sim mode: finished measurements waiting for their release, by capture stamp.
  std::map<ros::Time, poi_motion::VisionMeasurement::Ptr> finished_;
  //! Sim mode: releases that came before their frame was done (capture stamps).
  std::map<ros::Time, bool> released_early_;
  //! Images waiting for the camera_info of their stamp, and camera_infos for their image.
  std::map<ros::Time, sensor_msgs::ImageConstPtr> images_waiting_;
  std::map<ros::Time, sensor_msgs::CameraInfoConstPtr> infos_waiting_;
  bool have_last_ = false;                                  //!< a frame was accepted (since the clock last went back)
  ros::Time last_stamp_;                                    //!< the stamp of the last accepted frame
  std::uint64_t images_received_ = 0;                       //!< camera/image messages received
  std::uint64_t infos_received_ = 0;                        //!< camera/camera_info messages received
  std::uint64_t images_unpaired_ = 0;                       //!< images whose camera_info never came (dropped)
  std::uint64_t infos_unpaired_ = 0;                        //!< camera_infos whose image never came (dropped)
  std::uint64_t refused_[kRefusalCount] = {};               //!< images refused, by Refusal
  std::uint64_t clock_resets_ = 0;                          //!< the clock went back: the stamp history forgotten
  std::uint64_t window_frames_ = 0;                         //!< frames (accepted or refused) of the current window
  std::uint64_t releases_received_ = 0;                     //!< sim/vision_release messages received
  std::uint64_t releases_unknown_ = 0;                      //!< releases of frames this node never had (or refused)
  std::uint64_t releases_future_ = 0;                       //!< releases refused: the capture is in the future
  std::uint64_t releases_dropped_ = 0;                      //!< early releases dropped (their list was full)
  std::uint64_t released_ = 0;                              //!< measurements published at their release
  std::uint64_t processed_ = 0;                             //!< frames localised
  std::uint64_t unmatched_ = 0;                             //!< measurements dropped (see frames_unmatched)
  std::uint64_t never_released_ = 0;                        //!< of those: older than a release, or the list full
  //! roscpp's drops per topic and publisher connection, as last read (its bus statistics).
  std::map<std::string, std::map<int, std::uint64_t>> bus_drops_;
  std::uint64_t status_counts_[kStatusCount] = {};          //!< results by DieStatus, since start
  std::uint64_t window_found_ = 0;                          //!< kFound results in the current window
  std::vector<double> latency_s_;                           //!< processing times of the current window [s]
  std::vector<double> latency_scratch_s_;                   //!< for percentiles, preallocated
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
