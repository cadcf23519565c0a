#include "poi_motion_ros/vision_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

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
    : nh_(nh), pnh_(pnh), localizer_(sc.localizer), pixel_m_(sc.camera.pixel_m), sigma_m_(sc.localizer_sigma_m),
      it_(nh) {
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
  if (delay_mode_ == DelayMode::kSim) {
    release_sub_ = nh_.subscribe("sim/vision_release", 1000, &VisionRos::on_release, this, hints);
  }
  camera_sub_ = it_.subscribeCamera("camera/image", 100, &VisionRos::on_image, this,
                                    image_transport::TransportHints("raw", hints, pnh_));
  // vision/measurement is advertised once the camera is connected: the
  // simulator takes that publisher as "a vision node is up" and from then on
  // waits for every frame, so none may go unseen.
  advertise_timer_ = nh_.createWallTimer(ros::WallDuration(kAdvertisePollS), &VisionRos::on_advertise_poll, this);
  ROS_INFO("vision: localiser %s, pixel %.3g um, delay mode %s", localizer_.params().subpixel ? "sub-pixel" : "pixel",
           pixel_m_ * 1e6, mode.c_str());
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
  camera_sub_.shutdown();
  release_sub_.shutdown();
}

void VisionRos::on_advertise_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (measurement_pub_ || camera_sub_.getNumPublishers() == 0) return;
  measurement_pub_ = nh_.advertise<Msg>("vision/measurement", 100);
  advertise_timer_.stop();
  ROS_INFO("vision: connected to the camera; publishing vision/measurement");
}

void VisionRos::on_image(const sensor_msgs::ImageConstPtr& image, const sensor_msgs::CameraInfoConstPtr& info) {
  guard_callback("vision", "image", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto t0 = std::chrono::steady_clock::now();
    poi_motion::DieMeasurement m;  // kNoDie by default; kBadImage below if the image cannot be read
    // Where the image lies on the sensor: roi.width 0 means the whole sensor.
    const bool whole = info->roi.width == 0;
    const double roi_x = whole ? 0.0 : static_cast<double>(info->roi.x_offset);
    const double roi_w = whole ? static_cast<double>(info->width) : static_cast<double>(info->roi.width);
    const bool info_fits = info->width > 0 && (whole || (info->roi.x_offset + info->roi.width <= info->width &&
                                                          info->roi.width == image->width));
    try {
      if (!info_fits) throw cv_bridge::Exception("camera_info does not describe this image");
      // Shares the message's buffer when it is mono8 already (the simulator's).
      const cv_bridge::CvImageConstPtr cv = cv_bridge::toCvShare(image, sensor_msgs::image_encodings::MONO8);
      m = localizer_.locate(cv->image);
    } catch (const cv_bridge::Exception& e) {
      if (!info_fits) ++bad_info_;
      ROS_WARN_THROTTLE(1.0, "vision: image of t = %.6f s (encoding '%s', %ux%u, sensor %u px, roi %u+%u) unusable: %s",
                        image->header.stamp.toSec(), image->encoding.c_str(), image->width, image->height, info->width,
                        info->roi.x_offset, info->roi.width, e.what());
      m = poi_motion::DieMeasurement{};
      m.status = DieStatus::kBadImage;
    }
    const double processing_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    auto out = boost::make_shared<Msg>();
    out->header.stamp = image->header.stamp;
    out->header.frame_id = info->header.frame_id.empty() ? image->header.frame_id : info->header.frame_id;
    // From the optical axis (the sensor's centre): the ROI centre's pixel
    // offset, whole pixels, then the die within the ROI.
    const double roi_center_px = roi_x + std::floor(0.5 * roi_w) - std::floor(0.5 * static_cast<double>(info->width));
    out->x_m = roi_center_px * pixel_m_ + m.x_m;
    out->sigma_m = sigma_m_;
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
  });
}

void VisionRos::deliver(const poi_motion::VisionMeasurement::Ptr& out) {
  if (!measurement_pub_) {
    ++unmatched_;  // before vision/measurement is up nobody waits for it
    return;
  }
  if (delay_mode_ == DelayMode::kSim) {
    const auto early = released_early_.find(out->header.stamp);
    if (early == released_early_.end()) {
      if (finished_.size() >= kMaxWaiting) {
        ++unmatched_;
        ROS_WARN_THROTTLE(1.0, "vision: %zu measurements wait for their release; the oldest is dropped",
                          finished_.size());
        finished_.erase(finished_.begin());
      }
      finished_[out->header.stamp] = out;
      return;
    }
    released_early_.erase(early);
  }
  measurement_pub_.publish(out);
}

void VisionRos::on_release(const std_msgs::TimeConstPtr& msg) {
  guard_callback("vision", "release", &callback_errors_, [&] {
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
  });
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
  st.values.push_back(diag_kv("frames with an unfitting camera_info", bad_info_));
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
