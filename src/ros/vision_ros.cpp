#include "poi_motion_ros/vision_ros.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include <boost/make_shared.hpp>
#include <cv_bridge/cv_bridge.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <sensor_msgs/image_encodings.h>

#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {

using poi_motion::DieStatus;
using Msg = poi_motion::VisionMeasurement;

static_assert(static_cast<int>(DieStatus::kFound) == Msg::STATUS_FOUND, "DieStatus numbering");
static_assert(static_cast<int>(DieStatus::kNoDie) == Msg::STATUS_NO_DIE, "DieStatus numbering");
static_assert(static_cast<int>(DieStatus::kPartialDie) == Msg::STATUS_PARTIAL_DIE, "DieStatus numbering");
static_assert(static_cast<int>(DieStatus::kSeveralCandidates) == Msg::STATUS_SEVERAL_CANDIDATES,
              "DieStatus numbering");
static_assert(static_cast<int>(DieStatus::kBadImage) == Msg::STATUS_BAD_IMAGE, "DieStatus numbering");

}  // namespace

VisionRos::VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : VisionRos(nh, pnh, load_scenario_from_params(pnh)) {}

VisionRos::VisionRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc)
    : nh_(nh), pnh_(pnh), localizer_(sc.localizer), h_encoder_s_(sc.h_encoder_s), it_(nh) {
  const std::string mode = optional_param<std::string>(pnh_, "processing_delay_mode", "sim", "a string");
  if (mode == "sim") {
    delay_mode_ = DelayMode::kSim;
  } else if (mode == "wall") {
    delay_mode_ = DelayMode::kWall;
  } else {
    throw poi_motion::ConfigError(pnh_.resolveName("processing_delay_mode") + " = '" + mode +
                                  "': must be 'sim' or 'wall'");
  }
  diagnostics_every_frames_ = optional_param(pnh_, "diagnostics_every_frames", 100, "an integer", 0, 1000000);
  latency_s_.reserve(static_cast<std::size_t>(diagnostics_every_frames_));
  latency_scratch_s_.reserve(static_cast<std::size_t>(diagnostics_every_frames_));

  if (diagnostics_every_frames_ > 0) {
    diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  }
  // Lock-step: every message is waited for, so Nagle's algorithm would only add delay.
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  info_sub_ = nh_.subscribe("camera/frame_info", 100, &VisionRos::on_frame_info, this, hints);
  if (delay_mode_ == DelayMode::kSim) {
    release_sub_ = nh_.subscribe("sim/vision_release", 1000, &VisionRos::on_release, this, hints);
  }
  image_sub_ = it_.subscribe("camera/image", 100, &VisionRos::on_image, this,
                             image_transport::TransportHints("raw", hints, pnh_));
  // vision/measurement is advertised once both camera topics are connected:
  // the simulator takes that publisher as "a vision node is up" and from then
  // on waits for every frame, so none may go unseen.
  advertise_timer_ = nh_.createWallTimer(ros::WallDuration(kAdvertisePollS), &VisionRos::on_advertise_poll, this);
  ROS_INFO("vision: localiser %s, pixel %.3g um, delay mode %s", localizer_.params().subpixel ? "sub-pixel" : "pixel",
           localizer_.params().pixel_m * 1e6, mode.c_str());
}

std::uint64_t VisionRos::frames_processed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return processed_;
}

std::uint64_t VisionRos::frames_unmatched() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return unmatched_;
}

VisionRos::~VisionRos() {
  advertise_timer_.stop();
  info_sub_.shutdown();
  image_sub_.shutdown();
}

void VisionRos::on_advertise_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (measurement_pub_ || info_sub_.getNumPublishers() == 0 || image_sub_.getNumPublishers() == 0) return;
  measurement_pub_ = nh_.advertise<Msg>("vision/measurement", 100);
  advertise_timer_.stop();
  ROS_INFO("vision: connected to the camera; publishing vision/measurement");
}

void VisionRos::on_frame_info(const poi_motion::FrameInfoConstPtr& info) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = images_.find(info->header.stamp);
  if (it != images_.end()) {
    const auto waiting = it->second;
    images_.erase(it);
    process(waiting.first, *info, waiting.second);
    return;
  }
  if (infos_.size() >= kMaxWaiting) {
    ++unmatched_;
    ROS_WARN_THROTTLE(1.0, "vision: frame info of t = %.6f s never got its image; dropped",
                      infos_.begin()->first.toSec());
    infos_.erase(infos_.begin());
  }
  infos_.emplace(info->header.stamp, *info);
}

void VisionRos::on_image(const sensor_msgs::ImageConstPtr& image) {
  const ros::Time arrival = delay_mode_ == DelayMode::kWall ? ros::Time::now() : ros::Time();
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = infos_.find(image->header.stamp);
  if (it != infos_.end()) {
    const poi_motion::FrameInfo info = it->second;
    infos_.erase(it);
    process(image, info, arrival);
    return;
  }
  if (images_.size() >= kMaxWaiting) {
    ++unmatched_;
    ROS_WARN_THROTTLE(1.0, "vision: image of t = %.6f s has no frame info (capture tick unknown); dropped",
                      images_.begin()->first.toSec());
    images_.erase(images_.begin());
  }
  images_.emplace(image->header.stamp, std::make_pair(image, arrival));
}

void VisionRos::process(const sensor_msgs::ImageConstPtr& image, const poi_motion::FrameInfo& info,
                        const ros::Time& arrival) {
  const auto t0 = std::chrono::steady_clock::now();
  poi_motion::DieMeasurement m;  // kNoDie by default; kBadImage below if the image cannot be read
  try {
    // Shares the message's buffer when it is mono8 already (the simulator's).
    const cv_bridge::CvImageConstPtr cv = cv_bridge::toCvShare(image, sensor_msgs::image_encodings::MONO8);
    m = localizer_.locate(cv->image);
  } catch (const cv_bridge::Exception& e) {
    ROS_WARN_THROTTLE(1.0, "vision: image of t = %.6f s (encoding '%s') unreadable: %s", image->header.stamp.toSec(),
                      image->encoding.c_str(), e.what());
    m = poi_motion::DieMeasurement{};
    m.status = DieStatus::kBadImage;
  }
  const double processing_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  (void)arrival;
  auto out = boost::make_shared<Msg>();
  out->header.stamp = info.header.stamp;
  out->header.frame_id = "camera";
  out->capture_tick = info.capture_tick;
  out->x_camera_m = m.x_m;
  out->position_m = info.roi_center_m + m.x_m;
  out->status = static_cast<std::uint8_t>(m.status);
  out->confidence = m.confidence;
  deliver(out);

  ++processed_;
  ++status_counts_[static_cast<std::size_t>(m.status) < kStatusCount ? static_cast<std::size_t>(m.status) : 0];
  if (diagnostics_every_frames_ > 0) {
    if (m.status == DieStatus::kFound) ++window_found_;
    latency_s_.push_back(processing_s);
    if (latency_s_.size() >= static_cast<std::size_t>(diagnostics_every_frames_)) publish_diagnostics();
  }
}

void VisionRos::deliver(const poi_motion::VisionMeasurement::Ptr& out) {
  if (!measurement_pub_) {
    ++unmatched_;  // before vision/measurement is up nobody waits for it
    return;
  }
  if (delay_mode_ == DelayMode::kSim) {
    const auto early = released_early_.find(out->capture_tick);
    if (early == released_early_.end()) {
      if (finished_.size() >= kMaxWaiting) {
        ++unmatched_;
        ROS_WARN_THROTTLE(1.0, "vision: %zu measurements wait for their release; the oldest is dropped",
                          finished_.size());
        finished_.erase(finished_.begin());
      }
      finished_[out->capture_tick] = out;
      return;
    }
    released_early_.erase(early);
  }
  measurement_pub_.publish(out);
}

void VisionRos::on_release(const std_msgs::UInt64ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = finished_.find(msg->data);
  if (it != finished_.end()) {
    measurement_pub_.publish(it->second);
    finished_.erase(it);
    return;
  }
  // Not done yet (its image may still be on the way), or a frame from before
  // this node started: remembered for a while, counted if it never comes.
  if (released_early_.size() >= kMaxWaiting) {
    ++releases_unknown_;
    released_early_.erase(released_early_.begin());
  }
  released_early_[msg->data] = true;
}

void VisionRos::publish_diagnostics() {
  latency_scratch_s_.assign(latency_s_.begin(), latency_s_.end());
  const double p50 = poi_motion::percentile_in_place(latency_scratch_s_, 50.0), p99 = poi_motion::percentile_in_place(latency_scratch_s_, 99.0),
               max = *std::max_element(latency_s_.begin(), latency_s_.end());
  static const char* const kNames[kStatusCount] = {"frames found", "frames no die", "frames partial die",
                                                   "frames several candidates", "frames bad image"};
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion vision";
  st.hardware_id = "camera";
  if (window_found_ > 0) {
    st.level = diagnostic_msgs::DiagnosticStatus::OK;
    st.message = "die found in " + std::to_string(window_found_) + " of the last " + std::to_string(latency_s_.size()) +
                 " frames";
  } else {
    st.level = diagnostic_msgs::DiagnosticStatus::WARN;
    st.message = "no die found in the last " + std::to_string(latency_s_.size()) + " frames";
  }
  st.values.push_back(diag_kv("frames", std::to_string(processed_)));
  for (std::size_t i = 0; i < kStatusCount; ++i) st.values.push_back(diag_kv(kNames[i], std::to_string(status_counts_[i])));
  st.values.push_back(diag_kv("frames unmatched", std::to_string(unmatched_)));
  st.values.push_back(diag_kv("releases of unknown frames", releases_unknown_));
  st.values.push_back(diag_kv("latency p50 [ms]", diag_number(p50 * 1e3)));
  st.values.push_back(diag_kv("latency p99 [ms]", diag_number(p99 * 1e3)));
  st.values.push_back(diag_kv("latency max [ms]", diag_number(max * 1e3)));
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
  latency_s_.clear();
  window_found_ = 0;
}

}  // namespace poi_motion_ros
