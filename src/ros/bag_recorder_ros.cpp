#include "poi_motion_ros/bag_recorder_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <filesystem>
#include <sstream>

#include <poi_motion/LearningSummary.h>
#include <poi_motion/TrialSummary.h>
#include <std_msgs/Bool.h>
#include <std_msgs/UInt64.h>
#include <diagnostic_msgs/DiagnosticArray.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {

constexpr double kPollS = 0.05;

}  // namespace

BagRecorderRos::BagRecorderRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  path_ = required_string_param(pnh_, "bag", "the output .bag path");
  for (const std::string& t : topic_list_param(pnh_, "topics", true, {})) topics_.push_back(nh_.resolveName(t));
  for (const std::string& t : topic_list_param(pnh_, "wait_for", false, topics_)) {
    const std::string r = nh_.resolveName(t);
    if (std::find(topics_.begin(), topics_.end(), r) == topics_.end())
      throw poi_motion::ConfigError(pnh_.resolveName("wait_for") + " = " + t + ": not one of ~topics");
    wait_for_.push_back(r);
  }
  const int queue = optional_param(pnh_, "queue_size", 1000000, "an integer", 1, 100000000);
  quiet_s_ = optional_param(pnh_, "quiet_s", quiet_s_, "a number of seconds", 0.0, 60.0);
  summary_topic_ = nh_.resolveName(optional_param<std::string>(pnh_, "close_after", "sim/trial_summary", "a topic name"));

  // Never through a symlink (a bag path in a shared folder could point at
  // someone's file): the bag itself and its folder must be what they say.
  namespace fs = std::filesystem;
  const fs::path folder = fs::path(path_).parent_path();
  if (!folder.empty() && !fs::exists(folder)) {
    fs::create_directories(folder);
    fs::permissions(folder, fs::perms::owner_all, fs::perm_options::replace);  // a new run folder: ours alone
  }
  if (fs::is_symlink(fs::symlink_status(path_)) || (!folder.empty() && fs::is_symlink(fs::symlink_status(folder)))) {
    throw poi_motion::ConfigError(pnh_.resolveName("bag") + " = " + path_ +
                                  ": is (or is in) a symbolic link; refused (give a plain path)");
  }
  bag_ = std::make_unique<rosbag::Bag>();
  bag_->open(path_, rosbag::bagmode::Write);  // throws rosbag::BagException naming the file
  open_ = true;
  last_message_ = ros::WallTime::now();

  ready_pub_ = nh_.advertise<std_msgs::Bool>("recorder/ready", 1, /*latch=*/true);
  closed_pub_ = nh_.advertise<std_msgs::UInt64>("recorder/closed", 1, /*latch=*/true);
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  // The evaluator's word that the run is over: after the job's last die, but
  // also when the run ended before it (a supervisor fault held the job, a
  // cancelled goal, a diverged unsupervised test run), when no summary says
  // last and the bag would otherwise stay open.
  evaluation_done_sub_ = nh_.subscribe<std_msgs::UInt64>(
      "sim/evaluation_done", 1,
      [this](const std_msgs::UInt64::ConstPtr&) {
        guard_callback("recorder", "evaluation_done", &callback_errors_, [&] {
          std::lock_guard<std::mutex> lock(mutex_);
          run_over_ = true;
        });
      },
      ros::VoidConstPtr(), hints);
  for (const std::string& t : topics_) {
    counts_[t] = 0;
    boost::function<void(const ros::MessageEvent<topic_tools::ShapeShifter const>&)> cb =
        [this, t](const ros::MessageEvent<topic_tools::ShapeShifter const>& ev) { on_message(t, ev); };
    subs_.push_back(nh_.subscribe<topic_tools::ShapeShifter>(t, static_cast<std::uint32_t>(queue), cb,
                                                             ros::VoidConstPtr(), hints));
  }
  ROS_INFO("recorder: %zu topics to %s", topics_.size(), path_.c_str());
  poll_timer_ = nh_.createWallTimer(ros::WallDuration(kPollS), &BagRecorderRos::on_poll, this);
}

BagRecorderRos::~BagRecorderRos() {
  poll_timer_.stop();
  for (ros::Subscriber& s : subs_) s.shutdown();
  std::lock_guard<std::mutex> lock(mutex_);
  close_bag();
}

std::map<std::string, std::uint64_t> BagRecorderRos::counts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counts_;
}

void BagRecorderRos::on_message(const std::string& topic,
                                const ros::MessageEvent<topic_tools::ShapeShifter const>& ev) {
  guard_callback("recorder", "message", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!open_) return;
    const ros::Time t = std::max(ev.getReceiptTime(), ros::TIME_MIN);
    try {
      bag_->write(topic, t, *ev.getConstMessage(), ev.getConnectionHeaderPtr());
    } catch (const std::exception& e) {
      // A full disk or a write error stops the recording, never the loop or
      // the manager: what was written stays (rosbag reindex recovers it).
      ROS_ERROR("recorder: writing %s to %s failed (%s): the recording stops here after %llu messages; "
                "the run goes on", topic.c_str(), path_.c_str(), e.what(), static_cast<unsigned long long>(total_));
      ++write_errors_;
      failed_ = true;
      close_bag();
      publish_diagnostics();
      return;
    }
    ++counts_[topic];
    ++total_;
    // The run is quiet when its data stops; /diagnostics goes on (wall-time
    // timers of several nodes, this one's own) and would keep it open.
    if (topic != "/diagnostics") last_message_ = ros::WallTime::now();
    if (topic == summary_topic_) {
      const topic_tools::ShapeShifter& m = *ev.getConstMessage();
      if (m.getDataType() == ros::message_traits::datatype<poi_motion::TrialSummary>()) {
        run_over_ = run_over_ || m.instantiate<poi_motion::TrialSummary>()->last;
      } else if (m.getDataType() == ros::message_traits::datatype<poi_motion::LearningSummary>()) {
        run_over_ = run_over_ || m.instantiate<poi_motion::LearningSummary>()->last;
      }
    }
  });
}

void BagRecorderRos::on_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!ready_) {
    std::size_t i = 0;
    for (const std::string& t : topics_) {
      const bool waited = std::find(wait_for_.begin(), wait_for_.end(), t) != wait_for_.end();
      if (waited && subs_[i].getNumPublishers() == 0) return;
      ++i;
    }
    ready_ = true;
    std_msgs::Bool b;
    b.data = true;
    ready_pub_.publish(b);
    ROS_INFO("recorder: every awaited topic has a publisher; ready");
  }
  if (open_ && run_over_ && (ros::WallTime::now() - last_message_).toSec() >= quiet_s_) close_bag();
  if (due(&last_diagnostics_, 1.0)) publish_diagnostics();
}

void BagRecorderRos::publish_diagnostics() {
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion recorder";
  st.hardware_id = "poi_motion";
  st.values.push_back(diag_kv("bag", path_));
  st.values.push_back(diag_kv("recording", open_));
  st.values.push_back(diag_kv("messages written", total_));
  st.values.push_back(diag_kv("write errors", write_errors_));
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  if (failed_) {
    st.level = diagnostic_msgs::DiagnosticStatus::ERROR;
    st.message = "recording stopped on a write error after " + std::to_string(total_) +
                 " messages (a full disk?); the run goes on; rosbag reindex recovers the bag";
  } else {
    st.level = diagnostic_msgs::DiagnosticStatus::OK;
    st.message = open_ ? "recording" : "closed";
  }
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
}

void BagRecorderRos::close_bag() {
  if (!open_) return;
  open_ = false;
  try {
    bag_->close();
  } catch (const std::exception& e) {
    // Never out of a callback or the destructor: said, counted, and the
    // run is told the recording is over all the same.  The bag object is
    // let go of, not destroyed: its destructor would try the close again.
    (void)bag_.release();
    ++write_errors_;
    failed_ = true;
    ROS_ERROR("recorder: closing %s failed (%s); what was written may need `rosbag reindex`", path_.c_str(),
              e.what());
  }
  std::ostringstream o;
  for (const auto& [topic, n] : counts_) o << " " << topic << "=" << n;
  ROS_INFO("recorder: %s closed, %llu messages:%s", path_.c_str(), static_cast<unsigned long long>(total_),
           o.str().c_str());
  std_msgs::UInt64 c;
  c.data = total_;
  closed_pub_.publish(c);
}

}  // namespace poi_motion_ros
