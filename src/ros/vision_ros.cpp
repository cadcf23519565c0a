#include "poi_motion_ros/vision_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <iterator>

#include <boost/make_shared.hpp>
#include <opencv2/core.hpp>
#include <ros/network.h>
#include <ros/xmlrpc_manager.h>
#include <xmlrpcpp/XmlRpcClient.h>
#include <xmlrpcpp/XmlRpcException.h>
#include <xmlrpcpp/XmlRpcValue.h>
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
  max_future_stamp_s_ = optional_param(pnh_, "max_future_stamp_s", 0.1, "a number of seconds", 0.0, 3600.0);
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
  // Image and camera_info paired here, not by image_transport's
  // CameraSubscriber, whose synchronizer drops what it cannot pair without a count.
  image_sub_ = it_.subscribe("camera/image", 100, &VisionRos::on_image, this,
                             image_transport::TransportHints("raw", hints, pnh_));
  info_sub_ = nh_.subscribe("camera/camera_info", 100, &VisionRos::on_info, this, hints);
  // vision/measurement is advertised once the camera is connected: the
  // simulator takes that publisher as "a vision node is up" and from then on
  // waits for every frame, so none may go unseen.
  advertise_timer_ = nh_.createWallTimer(ros::WallDuration(kAdvertisePollS), &VisionRos::on_advertise_poll, this);
  if (diagnostics_every_frames_ > 0) {
    bus_stats_timer_ = nh_.createWallTimer(ros::WallDuration(kBusStatsS), &VisionRos::on_bus_stats, this);
  }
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
  bus_stats_timer_.stop();
  image_sub_.shutdown();
  info_sub_.shutdown();
  release_sub_.shutdown();
}

void VisionRos::on_advertise_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (measurement_pub_ || image_sub_.getNumPublishers() == 0) return;
  measurement_pub_ = nh_.advertise<Msg>("vision/measurement", 100);
  advertise_timer_.stop();
  ROS_INFO("vision: connected to the camera; publishing vision/measurement");
}

namespace {

//! Parks `msg` under `stamp` until its partner comes: the oldest goes (counted
//! in *dropped) when `waiting` is full, as does one it replaces (same stamp).
template <class Ptr>
void park(std::map<ros::Time, Ptr>* waiting, const ros::Time& stamp, const Ptr& msg, std::size_t max,
          std::uint64_t* dropped) {
  auto it = waiting->find(stamp);
  if (it != waiting->end()) {
    ++*dropped;
    it->second = msg;
    return;
  }
  if (waiting->size() >= max) {
    ++*dropped;
    waiting->erase(waiting->begin());
  }
  (*waiting)[stamp] = msg;
}

//! Takes the partner of `stamp` out of `waiting` (null: none); the ones older
//! than it never get theirs (frames come in stamp order): dropped, counted.
template <class Ptr>
Ptr take(std::map<ros::Time, Ptr>* waiting, const ros::Time& stamp, std::uint64_t* dropped) {
  const auto it = waiting->find(stamp);
  if (it == waiting->end()) return Ptr();
  Ptr out = it->second;
  *dropped += static_cast<std::uint64_t>(std::distance(waiting->begin(), it));
  waiting->erase(waiting->begin(), std::next(it));
  return out;
}

//! Drops (and counts) what waits in `waiting` from before `stamp`: a frame of that stamp was paired.
template <class Ptr>
void drop_older(std::map<ros::Time, Ptr>* waiting, const ros::Time& stamp, std::uint64_t* dropped) {
  const auto end = waiting->lower_bound(stamp);
  *dropped += static_cast<std::uint64_t>(std::distance(waiting->begin(), end));
  waiting->erase(waiting->begin(), end);
}

std::string fmt(const char* f, ...) __attribute__((format(printf, 1, 2)));
std::string fmt(const char* f, ...) {
  char buf[512];
  va_list ap;
  va_start(ap, f);
  std::vsnprintf(buf, sizeof buf, f, ap);
  va_end(ap);
  return buf;
}

template <std::size_t N>
bool all_finite(const boost::array<double, N>& a) {
  return std::all_of(a.begin(), a.end(), [](double v) { return std::isfinite(v); });
}

const char* const kRefusalNames[] = {"images refused: encoding", "images refused: size or step",
                                     "images refused: camera_info", "images refused: stamp in the future",
                                     "images refused: stamp not after the last frame's", "images refused: unreadable"};

}  // namespace

void VisionRos::on_image(const sensor_msgs::ImageConstPtr& image) {
  guard_callback("vision", "image", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    ++images_received_;
    const sensor_msgs::CameraInfoConstPtr info = take(&infos_waiting_, image->header.stamp, &infos_unpaired_);
    if (!info) {
      park(&images_waiting_, image->header.stamp, image, kMaxUnpaired, &images_unpaired_);
      return;
    }
    drop_older(&images_waiting_, image->header.stamp, &images_unpaired_);
    process(*image, *info);
  });
}

void VisionRos::on_info(const sensor_msgs::CameraInfoConstPtr& info) {
  guard_callback("vision", "camera_info", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    ++infos_received_;
    const sensor_msgs::ImageConstPtr image = take(&images_waiting_, info->header.stamp, &images_unpaired_);
    if (!image) {
      park(&infos_waiting_, info->header.stamp, info, kMaxUnpaired, &infos_unpaired_);
      return;
    }
    drop_older(&infos_waiting_, info->header.stamp, &infos_unpaired_);
    process(*image, *info);
  });
}

VisionRos::Refusal VisionRos::check(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo& info,
                                    std::string* why) {
  namespace enc = sensor_msgs::image_encodings;
  // The image: mono8, its size, step and data consistent (64-bit products: no wrap).
  if (image.encoding != enc::MONO8) {
    *why = fmt("encoding '%.40s' (accepted: mono8)", image.encoding.c_str());
    return kEncoding;
  }
  const std::uint64_t w = image.width, h = image.height, step = image.step, bytes = image.data.size();
  if (w < 1 || w > kMaxSidePx || h < 1 || h > kMaxSidePx) {
    *why = fmt("width x height = %llu x %llu px (accepted: 1 .. %u each)", static_cast<unsigned long long>(w),
               static_cast<unsigned long long>(h), kMaxSidePx);
    return kSize;
  }
  if (step < w || step > kMaxSidePx) {
    *why = fmt("step = %llu bytes (accepted: width %llu .. %u)", static_cast<unsigned long long>(step),
               static_cast<unsigned long long>(w), kMaxSidePx);
    return kSize;
  }
  if (bytes != step * h) {
    *why = fmt("data = %llu bytes (accepted: step x height = %llu)", static_cast<unsigned long long>(bytes),
               static_cast<unsigned long long>(step * h));
    return kSize;
  }
  // Its camera_info: the sensor, the ROI on it and the image's size, no binning, a finite calibration.
  const std::uint64_t sw = info.width, sh = info.height;
  if (sw < 1 || sw > kMaxSidePx || sh < 1 || sh > kMaxSidePx) {
    *why = fmt("camera_info width x height = %llu x %llu px (the sensor; accepted: 1 .. %u each)",
               static_cast<unsigned long long>(sw), static_cast<unsigned long long>(sh), kMaxSidePx);
    return kInfo;
  }
  if (info.binning_x > 1 || info.binning_y > 1) {
    *why = fmt("camera_info binning = %u x %u (accepted: 0 or 1, no binning)", info.binning_x, info.binning_y);
    return kInfo;
  }
  const sensor_msgs::RegionOfInterest& roi = info.roi;
  // roi width (height) 0: the sensor's whole width (height), as the CameraInfo definition has it.
  const std::uint64_t rx = roi.x_offset, rw = roi.width == 0 ? sw : roi.width;
  const std::uint64_t ry = roi.y_offset, rh = roi.height == 0 ? sh : roi.height;
  if (roi.width == 0 ? rx != 0 : rx + rw > sw) {
    *why = fmt("camera_info roi x_offset + width = %llu + %u px (accepted: within the sensor's %llu; width 0: "
               "x_offset 0)", static_cast<unsigned long long>(rx), roi.width, static_cast<unsigned long long>(sw));
    return kInfo;
  }
  if (roi.height == 0 ? ry != 0 : ry + rh > sh) {
    *why = fmt("camera_info roi y_offset + height = %llu + %u px (accepted: within the sensor's %llu; height 0: "
               "y_offset 0)", static_cast<unsigned long long>(ry), roi.height, static_cast<unsigned long long>(sh));
    return kInfo;
  }
  if (rw != w || rh != h) {
    *why = fmt("camera_info roi %llu x %llu px for an image of %llu x %llu (accepted: the image's size; roi 0: "
               "the sensor's)", static_cast<unsigned long long>(rw), static_cast<unsigned long long>(rh),
               static_cast<unsigned long long>(w), static_cast<unsigned long long>(h));
    return kInfo;
  }
  if (!all_finite(info.K) || !all_finite(info.R) || !all_finite(info.P) ||
      !std::all_of(info.D.begin(), info.D.end(), [](double v) { return std::isfinite(v); }) || info.D.size() > 64) {
    *why = fmt("camera_info calibration not finite (K[0] = %g, K[2] = %g, %zu D coefficients; accepted: finite D "
               "(at most 64), K, R, P)", info.K[0], info.K[2], info.D.size());
    return kInfo;
  }
  if (!image.header.frame_id.empty() && !info.header.frame_id.empty() &&
      image.header.frame_id != info.header.frame_id) {
    *why = fmt("camera_info frame_id '%.40s' for an image in '%.40s' (accepted: the same frame)",
               info.header.frame_id.c_str(), image.header.frame_id.c_str());
    return kInfo;
  }
  // The stamp: against the clock (seconds as doubles: no ros::Time overflow) and the last frame.
  const double t = image.header.stamp.toSec(), now = ros::Time::now().toSec();
  if (have_last_ && now > 0.0 && now + max_future_stamp_s_ < last_stamp_.toSec()) {
    // The clock went back (a new run, a bag looped): what came before is of another time.
    ++clock_resets_;
    ROS_WARN("vision: the clock went back to %.6f s (last frame %.6f s): the stamp history is forgotten", now,
             last_stamp_.toSec());
    have_last_ = false;
  }
  if (now > 0.0 && t > now + max_future_stamp_s_) {
    *why = fmt("stamp %.9f s, %.3g s ahead of the clock (accepted: at most ~max_future_stamp_s = %g s ahead)", t,
               t - now, max_future_stamp_s_);
    return kStampFuture;
  }
  if (have_last_ && image.header.stamp <= last_stamp_) {
    *why = fmt("stamp %.9f s (accepted: after the last frame's, %.9f s: frames come in stamp order, once each)", t,
               last_stamp_.toSec());
    return kStampOld;
  }
  return kRefusalCount;
}

void VisionRos::process(const sensor_msgs::Image& image_msg, const sensor_msgs::CameraInfo& info_msg) {
  const auto t0 = std::chrono::steady_clock::now();
  ++window_frames_;
  std::string why;
  Refusal refusal = check(image_msg, info_msg, &why);
  poi_motion::DieMeasurement m;
  if (refusal == kRefusalCount) {
    try {
      // The checks above make the image readable as it is (no copy: the message's buffer).
      const cv::Mat view(static_cast<int>(image_msg.height), static_cast<int>(image_msg.width), CV_8UC1,
                         const_cast<std::uint8_t*>(image_msg.data.data()), static_cast<std::size_t>(image_msg.step));
      m = localizer_.locate(view);
    } catch (const std::exception& e) {
      refusal = kUnreadable;
      why = fmt("not localisable: %.200s", e.what());
    }
  }
  if (refusal != kRefusalCount) {
    // No measurement from a refused frame.
    ++refused_[refusal];
    ROS_WARN_THROTTLE(1.0, "vision: image of t = %.6f s refused: %s (%llu refused so far for this reason)",
                      image_msg.header.stamp.toSec(), why.c_str(), static_cast<unsigned long long>(refused_[refusal]));
    if (diagnostics_every_frames_ > 0 && window_frames_ >= static_cast<std::uint64_t>(diagnostics_every_frames_)) {
      publish_diagnostics();
    }
    return;
  }
  have_last_ = true;
  last_stamp_ = image_msg.header.stamp;
  // Early releases of older frames: those frames will not come now.
  for (auto it = released_early_.begin(); it != released_early_.end() && it->first < last_stamp_;) {
    ++releases_unknown_;
    it = released_early_.erase(it);
  }
  const double processing_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  const bool whole = info_msg.roi.width == 0;
  const double roi_x = whole ? 0.0 : static_cast<double>(info_msg.roi.x_offset);
  const double roi_w = whole ? static_cast<double>(info_msg.width) : static_cast<double>(info_msg.roi.width);
  auto out = boost::make_shared<Msg>();
  out->header.stamp = image_msg.header.stamp;
  out->header.frame_id = info_msg.header.frame_id.empty() ? image_msg.header.frame_id : info_msg.header.frame_id;
  // From the optical axis (the sensor's centre): the ROI centre's pixel
  // offset, whole pixels, then the die within the ROI.
  const double roi_center_px = roi_x + std::floor(0.5 * roi_w) - std::floor(0.5 * static_cast<double>(info_msg.width));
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
    if (window_frames_ >= static_cast<std::uint64_t>(diagnostics_every_frames_)) publish_diagnostics();
  }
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
        ++never_released_;
        ROS_WARN_THROTTLE(1.0, "vision: %zu measurements wait for their release; the oldest is dropped",
                          finished_.size());
        finished_.erase(finished_.begin());
      }
      finished_[out->header.stamp] = out;
      return;
    }
    released_early_.erase(early);
    ++released_;
  }
  measurement_pub_.publish(out);
}

void VisionRos::on_release(const std_msgs::TimeConstPtr& msg) {
  guard_callback("vision", "release", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    ++releases_received_;
    const ros::Time& t = msg->data;
    const double now = ros::Time::now().toSec();
    if (now > 0.0 && t.toSec() > now + max_future_stamp_s_) {
      ++releases_future_;
      ROS_WARN_THROTTLE(1.0, "vision: release of a capture at %.9f s refused: %.3g s ahead of the clock (release "
                        "before capture; accepted: at most ~max_future_stamp_s = %g s ahead; %llu refused so far)",
                        t.toSec(), t.toSec() - now, max_future_stamp_s_,
                        static_cast<unsigned long long>(releases_future_));
      return;
    }
    const auto it = finished_.find(t);
    if (it != finished_.end()) {
      measurement_pub_.publish(it->second);
      ++released_;
      // Releases come in capture order: the older ones waiting now never get theirs.
      const auto older = static_cast<std::uint64_t>(std::distance(finished_.begin(), it));
      unmatched_ += older;
      never_released_ += older;
      finished_.erase(finished_.begin(), std::next(it));
      return;
    }
    if (have_last_ && t <= last_stamp_) {
      // Its frame is older than the last accepted one: it never came, was refused, or was released already.
      ++releases_unknown_;
      ROS_WARN_THROTTLE(1.0, "vision: release of a capture at %.9f s: no such frame waits (last frame %.9f s; "
                        "%llu unknown so far)", t.toSec(), last_stamp_.toSec(),
                        static_cast<unsigned long long>(releases_unknown_));
      return;
    }
    // Not done yet (its image may still be on the way): remembered, at most
    // kMaxWaiting of them; the oldest goes, counted.
    if (released_early_.size() >= kMaxWaiting) {
      ++releases_dropped_;
      ROS_WARN_THROTTLE(1.0, "vision: %zu releases wait for their frame; the oldest is dropped (%llu so far)",
                        released_early_.size(), static_cast<unsigned long long>(releases_dropped_));
      released_early_.erase(released_early_.begin());
    }
    released_early_[t] = true;
  });
}

void VisionRos::on_bus_stats(const ros::WallTimerEvent&) {
  // roscpp counts what its subscriber queues drop but tells only through the
  // node's XML-RPC getBusStats (TopicManager::getBusStats is private): asked
  // here, outside mutex_, twice a second.  The answer is [code, message,
  // [publications, subscriptions, services]]; a subscription is
  // [topic, [[connection id, bytes, messages, drops, _], ...]].  A link that
  // went away leaves its stats: the last value read is kept.
  std::map<std::string, std::map<int, std::uint64_t>> read;
  try {
    const std::string& uri = ros::XMLRPCManager::instance()->getServerURI();
    std::string host;
    std::uint32_t port = 0;
    if (!ros::network::splitURI(uri, host, port)) return;
    XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
    XmlRpc::XmlRpcValue params, result;
    params[0] = ros::this_node::getName();
    if (!client.execute("getBusStats", params, result) || result.getType() != XmlRpc::XmlRpcValue::TypeArray ||
        result.size() < 3 || result[2].getType() != XmlRpc::XmlRpcValue::TypeArray || result[2].size() < 2) {
      return;
    }
    XmlRpc::XmlRpcValue& subs = result[2][1];
    for (int i = 0; subs.getType() == XmlRpc::XmlRpcValue::TypeArray && i < subs.size(); ++i) {
      XmlRpc::XmlRpcValue& sub = subs[i];
      if (sub.getType() != XmlRpc::XmlRpcValue::TypeArray || sub.size() < 2 ||
          sub[0].getType() != XmlRpc::XmlRpcValue::TypeString) {
        continue;
      }
      const std::string topic = sub[0];
      XmlRpc::XmlRpcValue& conns = sub[1];
      for (int j = 0; conns.getType() == XmlRpc::XmlRpcValue::TypeArray && j < conns.size(); ++j) {
        XmlRpc::XmlRpcValue& c = conns[j];
        if (c.getType() == XmlRpc::XmlRpcValue::TypeArray && c.size() >= 4 &&
            c[0].getType() == XmlRpc::XmlRpcValue::TypeInt && c[3].getType() == XmlRpc::XmlRpcValue::TypeInt) {
          read[topic][static_cast<int>(c[0])] = static_cast<std::uint64_t>(std::max(0, static_cast<int>(c[3])));
        }
      }
    }
  } catch (const XmlRpc::XmlRpcException& e) {
    ROS_WARN_THROTTLE(10.0, "vision: roscpp's bus statistics unreadable: %s", e.getMessage().c_str());
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& t : read) {
    if (t.first != image_sub_.getTopic() && t.first != info_sub_.getTopic() &&
        (!release_sub_ || t.first != release_sub_.getTopic())) {
      continue;
    }
    for (const auto& c : t.second) bus_drops_[t.first][c.first] = c.second;
  }
}

std::uint64_t VisionRos::subscriber_drops(const std::string& topic) const {
  const auto it = bus_drops_.find(topic);
  std::uint64_t total = 0;
  if (it != bus_drops_.end()) {
    for (const auto& kv : it->second) total += kv.second;
  }
  return total;
}

void VisionRos::publish_diagnostics() {
  double p50 = 0.0, p99 = 0.0, max = 0.0;
  if (!latency_s_.empty()) {
    latency_scratch_s_.assign(latency_s_.begin(), latency_s_.end());
    p50 = poi_motion::percentile_in_place(latency_scratch_s_, 50.0);
    p99 = poi_motion::percentile_in_place(latency_scratch_s_, 99.0);
    max = *std::max_element(latency_s_.begin(), latency_s_.end());
  }
  static const char* const kNames[kStatusCount] = {"frames found", "frames no die", "frames partial die",
                                                   "frames several candidates", "frames bad image"};
  std::uint64_t refused = 0;
  for (std::size_t i = 0; i < kRefusalCount; ++i) refused += refused_[i];
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion vision";
  st.hardware_id = "camera";
  if (window_found_ > 0) {
    st.level = diagnostic_msgs::DiagnosticStatus::OK;
    st.message = "die found in " + std::to_string(window_found_) + " of the last " + std::to_string(window_frames_) +
                 " frames";
  } else {
    st.level = diagnostic_msgs::DiagnosticStatus::WARN;
    st.message = "no die found in the last " + std::to_string(window_frames_) + " frames";
  }
  if (refused > 0) st.message += "; " + std::to_string(refused) + " images refused since start";
  st.values.push_back(diag_kv("frames", std::to_string(processed_)));
  for (std::size_t i = 0; i < kStatusCount; ++i) st.values.push_back(diag_kv(kNames[i], std::to_string(status_counts_[i])));
  st.values.push_back(diag_kv("frames unmatched", std::to_string(unmatched_)));
  st.values.push_back(diag_kv("measurements never released", never_released_));
  st.values.push_back(diag_kv("measurements released", released_));
  st.values.push_back(diag_kv("images received", images_received_));
  st.values.push_back(diag_kv("camera_infos received", infos_received_));
  for (std::size_t i = 0; i < kRefusalCount; ++i) st.values.push_back(diag_kv(kRefusalNames[i], refused_[i]));
  st.values.push_back(diag_kv("images without camera_info", images_unpaired_));
  st.values.push_back(diag_kv("camera_infos without image", infos_unpaired_));
  st.values.push_back(diag_kv("images waiting for camera_info", images_waiting_.size()));
  st.values.push_back(diag_kv("camera_infos waiting for image", infos_waiting_.size()));
  st.values.push_back(diag_kv("clock went back", clock_resets_));
  st.values.push_back(diag_kv("releases received", releases_received_));
  st.values.push_back(diag_kv("releases of unknown frames", releases_unknown_));
  st.values.push_back(diag_kv("releases refused: capture in the future", releases_future_));
  st.values.push_back(diag_kv("releases dropped: early list full", releases_dropped_));
  st.values.push_back(diag_kv("measurements waiting for release", finished_.size()));
  st.values.push_back(diag_kv("releases waiting for frame", released_early_.size()));
  st.values.push_back(diag_kv("camera/image dropped by the subscriber queue",
                              subscriber_drops(image_sub_.getTopic())));
  st.values.push_back(diag_kv("camera/camera_info dropped by the subscriber queue",
                              subscriber_drops(info_sub_.getTopic())));
  if (release_sub_) {
    st.values.push_back(diag_kv("sim/vision_release dropped by the subscriber queue",
                                subscriber_drops(release_sub_.getTopic())));
  }
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  st.values.push_back(diag_kv("latency p50 [ms]", diag_number(p50 * 1e3)));
  st.values.push_back(diag_kv("latency p99 [ms]", diag_number(p99 * 1e3)));
  st.values.push_back(diag_kv("latency max [ms]", diag_number(max * 1e3)));
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
  latency_s_.clear();
  window_found_ = 0;
  window_frames_ = 0;
}

}  // namespace poi_motion_ros
