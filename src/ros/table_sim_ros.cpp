#include "poi_motion_ros/table_sim_ros.hpp"

#include <ros/callback_queue.h>

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <boost/make_shared.hpp>
#include <cv_bridge/cv_bridge.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <rosgraph_msgs/Clock.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/image_encodings.h>
#include <std_msgs/Time.h>

#include "poi_motion/AppliedForce.h"
#include "poi_motion/AccelerometerSample.h"
#include "poi_motion/EncoderSample.h"
#include "poi_motion/SimTruth.h"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

#include "poi_motion/VisionMeasurement.h"

namespace poi_motion_ros {

namespace {

using poi_motion::ConfigError;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kQueue = 1000;        // nothing is dropped at 8 kHz in lock-step
constexpr double kStartPollS = 0.01;        // peer check while waiting for tick 0
constexpr double kShutdownGraceS = 0.5;     // lets the last messages leave before shutdown
// The camera's sensor, of which the ROI is a window (CameraInfo.roi): its
// optical axis, the sensor's centre, is the "camera" frame's origin, at world
// x = kCameraX (its pose, on /tf_static).
constexpr std::uint32_t kSensorPx = 4096;
constexpr double kCameraX = 0.0;

const char* const kWorldFrame = "world";
const char* const kTableFrame = "table";
const char* const kCameraFrame = "camera";

geometry_msgs::TransformStamped transform_x(const ros::Time& stamp, const char* parent, const std::string& child,
                                            double x_m) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform.translation.x = x_m;
  t.transform.rotation.w = 1.0;
  return t;
}



}  // namespace

// ---------------------------------------------------------------------------
// Configuration

void TableSimOptions::validate(const std::string& ns) const {
  poi_motion::require_in_range(ns + "ack_timeout_s", ack_timeout_s, 1e-6, 1e6);
  poi_motion::require_in_range(ns + "start_timeout_s", start_timeout_s, 0.0, 1e6);
  poi_motion::require_in_range(ns + "recorder_close_timeout_s", recorder_close_timeout_s, 0.0, 1e6);
  poi_motion::require_in_range(ns + "max_real_time_factor", max_real_time_factor, 0.0, 1e6);
  poi_motion::require(command_timeout_ticks >= 1 && command_timeout_ticks <= 1000000, ns + "command_timeout_ticks",
                      command_timeout_ticks, "must be an integer in [1, 1000000]");
  poi_motion::require_in_range(ns + "command_wait_s", command_wait_s, 1e-3, 1e6);
  poi_motion::require(tf_every_n_ticks >= 1 && tf_every_n_ticks <= 1000000, ns + "tf_every_n_ticks",
                      tf_every_n_ticks, "must be an integer in [1, 1000000]");
  poi_motion::require(clock_every_n_ticks >= 1 && clock_every_n_ticks <= 1000000, ns + "clock_every_n_ticks",
                      clock_every_n_ticks, "must be an integer in [1, 1000000]");
}

TableSimOptions TableSimRos::read_options(const ros::NodeHandle& pnh) {
  TableSimOptions o;
  o.lockstep = optional_param(pnh, "lockstep", o.lockstep, "a bool");
  o.ack_timeout_s = optional_param(pnh, "ack_timeout_s", o.ack_timeout_s, "a number of seconds");
  o.start_timeout_s = optional_param(pnh, "start_timeout_s", o.start_timeout_s, "a number of seconds");
  o.publish_accelerometer = optional_param(pnh, "publish_accelerometer", o.publish_accelerometer, "a bool");
  o.shutdown_when_done = optional_param(pnh, "shutdown_when_done", o.shutdown_when_done, "a bool");
  o.tf_every_n_ticks = optional_param(pnh, "tf_every_n_ticks", o.tf_every_n_ticks, "an integer");
  o.clock_every_n_ticks = optional_param(pnh, "clock_every_n_ticks", o.clock_every_n_ticks, "an integer");
  o.wait_for_evaluator = optional_param(pnh, "wait_for_evaluator", o.wait_for_evaluator, "a bool");
  o.max_real_time_factor = optional_param(pnh, "max_real_time_factor", o.max_real_time_factor, "a number");
  o.wait_for_recorder = optional_param(pnh, "wait_for_recorder", o.wait_for_recorder, "a bool");
  o.recorder_close_timeout_s =
      optional_param(pnh, "recorder_close_timeout_s", o.recorder_close_timeout_s, "a number of seconds");
  o.command_timeout_ticks = optional_param(pnh, "command_timeout_ticks", o.command_timeout_ticks, "an integer");
  o.command_wait_s = optional_param(pnh, "command_wait_s", o.command_wait_s, "a number of seconds");
  o.controller_node = optional_param<std::string>(pnh, "controller_node", o.controller_node, "a node name");
  o.rt_priority = optional_param(pnh, "rt_priority", o.rt_priority, "an integer", 0, 99);
  o.rt_cpu = optional_param(pnh, "rt_cpu", o.rt_cpu, "an integer", -1, 1023);
  o.io_rt_priority = optional_param(pnh, "io_rt_priority", default_io_priority(o.rt_priority), "an integer", 0, 99);
  o.rt_poll_thread = optional_param(pnh, "rt_poll_thread", o.rt_poll_thread, "a bool");
  o.rt_lock_memory = optional_param(pnh, "rt_lock_memory", o.rt_lock_memory, "a bool");
  o.validate(pnh.getNamespace() + "/");
  return o;
}

TableSimRos::TableSimRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  sc_ = load_scenario_from_params(pnh_, &seed_);
  opt_ = read_options(pnh_);
  use_sim_time_ = false;
  ros::param::get("/use_sim_time", use_sim_time_);
  if (opt_.lockstep && !use_sim_time_) {
    throw ConfigError(pnh_.resolveName("lockstep") +
                      " = true needs /use_sim_time = true (the simulator drives /clock; set it in the launch "
                      "file before any node starts), or ~lockstep false for the wall-clock mode");
  }
  machine_ = std::make_unique<poi_motion::SimulatedMachine>(sc_, seed_);
  full_ = sc_.machine == poi_motion::Machine::kFull;
  ticks_per_die_ = sc_.ticks_per_iteration();
  total_ticks_ = sc_.total_ticks();
  tf_.reserve(1);
  schedule_ = std::make_unique<poi_motion::LockstepScheduler>(total_ticks_, opt_.ack_timeout_s, sc_.h_encoder_s,
                                                              opt_.max_real_time_factor);
  lifecycle_ = std::make_unique<poi_motion::RunLifecycle>(opt_.start_timeout_s, opt_.recorder_close_timeout_s,
                                                          kShutdownGraceS);
  // The peers of tick 0, in the order peers_present() reports them; the
  // controller's are essential, without the others the run starts after
  // ~start_timeout_s (one ack_timeout_s per missing measurement).
  lifecycle_->add_peer("a subscriber of encoder (the controller)", true);
  lifecycle_->add_peer("a publisher of command (the controller)", true);
  lifecycle_->add_peer("a publisher of vision/ack (the controller)", false);
  if (full_) {
    lifecycle_->add_peer("a subscriber of camera/image (the vision node)", false);
    lifecycle_->add_peer("a publisher of vision/measurement (the vision node)", false);
    lifecycle_->add_peer("a subscriber of sim/vision_release (the vision node)", false);
  } else {
    lifecycle_->add_peer("a subscriber of vision/measurement (the controller)", false);
  }
  if (opt_.wait_for_evaluator) {
    lifecycle_->add_peer("the evaluator (sim/evaluator_ready and a sim/truth subscriber)", false);
    evaluator_closer_ = lifecycle_->add_closer("the evaluator (sim/evaluation_done)");
  }
  if (opt_.wait_for_recorder) {
    lifecycle_->add_peer("the bag recorder (recorder/ready)", false);
    recorder_closer_ = lifecycle_->add_closer("the recorder (recorder/closed: its bag is closed)");
  }

  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  if (use_sim_time_) clock_pub_ = nh_.advertise<rosgraph_msgs::Clock>("/clock", kQueue);
  encoder_pub_ = nh_.advertise<poi_motion::EncoderSample>("encoder", kQueue);
  if (opt_.publish_accelerometer) accel_pub_ = nh_.advertise<poi_motion::AccelerometerSample>("accelerometer", kQueue);
  if (full_) {
    release_pub_ = nh_.advertise<std_msgs::Time>("sim/vision_release", kQueue);
    it_ = std::make_unique<image_transport::ImageTransport>(nh_);
    image_pub_ = it_->advertiseCamera("camera/image", kQueue);
    static_tf_ = std::make_unique<tf2_ros::StaticTransformBroadcaster>();
    static_tf_->sendTransform(transform_x(ros::Time(0.0), kWorldFrame, kCameraFrame, kCameraX));
    // Only to see whether a vision node is up (it publishes vision/measurement):
    // a frame nobody will localise is not waited for.
    vision_watch_sub_ = nh_.subscribe("vision/measurement", kQueue, &TableSimRos::on_vision_measurement, this, hints);
  } else {
    measurement_pub_ = nh_.advertise<poi_motion::VisionMeasurement>("vision/measurement", kQueue);
  }
  // Latched: a reporter that connects late still gets the final (last = true) summary.
  truth_pub_ = nh_.advertise<poi_motion::SimTruth>("sim/truth", kQueue);
  // Wall clock does not wait for the recorder: a queue of 8 s at 8 kHz, so a
  // recorder that falls behind on a loaded machine loses none of them.
  applied_pub_ = nh_.advertise<poi_motion::AppliedForce>("applied_force", 65536);
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  tf_broadcaster_ = std::make_unique<tf2_ros::TransformBroadcaster>();
  // Wall-clock mode: the commands on a callback queue and thread of their own
  // (the drive's fieldbus), not behind the other callbacks of the process.
  ros::NodeHandle cnh(nh_);
  if (!opt_.lockstep) {
    command_queue_ = std::make_unique<ros::CallbackQueue>();
    cnh.setCallbackQueue(command_queue_.get());
  }
  command_sub_ = cnh.subscribe("command", kQueue, &TableSimRos::on_command, this, hints);
  if (!opt_.lockstep) {
    command_q_ = std::make_unique<poi_motion::SpscQueue<CommandIn>>(1024);
    // The commands' path runs SCHED_FIFO below the loop (realtime_io.hpp):
    // their callback thread, and with ~rt_poll_thread roscpp's poll thread,
    // which reads the socket (and writes every message of the process to
    // other processes: off by default).
    if (opt_.rt_poll_thread) raise_poll_thread_priority(opt_.io_rt_priority);
    command_spinner_ = std::make_unique<RealtimeSpinner>(command_queue_.get(), opt_.io_rt_priority, "poi_sim_cmds");
    const IoGrant g = command_spinner_->grant();
    if (opt_.io_rt_priority > 0 && !g.fifo) {
      ROS_WARN("table_sim: the command thread at normal scheduling: %s", g.notes.c_str());
    }
  }
  ack_sub_ = nh_.subscribe("vision/ack", kQueue, &TableSimRos::on_ack, this, hints);
  if (opt_.wait_for_evaluator) {
    evaluator_ready_sub_ = nh_.subscribe("sim/evaluator_ready", 1, &TableSimRos::on_evaluator_ready, this, hints);
    evaluation_done_sub_ = nh_.subscribe("sim/evaluation_done", 1, &TableSimRos::on_evaluation_done, this, hints);
  }
  if (opt_.wait_for_recorder) {
    recorder_ready_sub_ = nh_.subscribe("recorder/ready", 1, &TableSimRos::on_recorder_ready, this, hints);
    recorder_closed_sub_ = nh_.subscribe("recorder/closed", 1, &TableSimRos::on_recorder_closed, this, hints);
  }
  ack_timer_ = nh_.createWallTimer(ros::WallDuration(opt_.ack_timeout_s), &TableSimRos::on_ack_timeout, this,
                                   /*oneshot=*/true, /*autostart=*/false);
  // Lock-step: a command that never comes must not hang the run.
  if (opt_.lockstep) {
    command_watch_timer_ = nh_.createWallTimer(ros::WallDuration(std::min(0.5, opt_.command_wait_s / 2.0)),
                                               &TableSimRos::on_command_watch, this);
  }
  pace_timer_ = nh_.createWallTimer(ros::WallDuration(1e-3), &TableSimRos::on_pace_timer, this,
                                    /*oneshot=*/true, /*autostart=*/false);
  ROS_INFO("table_sim: %s, %s machine, seed %llu, %zu dies x %d ticks (h = %g ms), %s; waiting up to %g s for the "
           "controller%s",
           sc_.name.c_str(), poi_motion::to_string(sc_.machine), static_cast<unsigned long long>(seed_),
           sc_.offsets_m.size(), ticks_per_die_, sc_.h_encoder_s * 1e3,
           opt_.lockstep ? "lock-step" : "wall clock", opt_.start_timeout_s, full_ ? " and the vision node" : "");
  // Last: from here on callbacks may run (in a nodelet manager, on another thread).
  last_start_info_ = ros::WallTime::now();
  lifecycle_->begin(wall_now_s());
  start_timer_ = nh_.createWallTimer(ros::WallDuration(kStartPollS), &TableSimRos::on_start_poll, this);
}

TableSimRos::~TableSimRos() {
  // The machine's loop first: it ticks under mutex_ until it is joined.
  if (rt_) rt_->stop();
  if (rt_thread_.joinable()) rt_thread_.join();
  // Removes the callbacks (waiting for one in progress) before the state goes.
  command_spinner_.reset();  // stopped and joined
  command_sub_.shutdown();
  ack_sub_.shutdown();
  recorder_ready_sub_.shutdown();
  recorder_closed_sub_.shutdown();
  vision_watch_sub_.shutdown();
  pace_timer_.stop();
  command_watch_timer_.stop();
  ack_timer_.stop();
  start_timer_.stop();
  shutdown_timer_.stop();
}

bool TableSimRos::done() const {
  std::lock_guard<std::mutex> lock(mutex_);
  const poi_motion::RunLifecycle::Phase p = lifecycle_->phase();
  return p == poi_motion::RunLifecycle::Phase::kFinishing || p == poi_motion::RunLifecycle::Phase::kDone;
}

bool TableSimRos::failed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return failed_;
}

TableSimStats TableSimRos::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return current_stats();
}

TableSimStats TableSimRos::current_stats() const {
  TableSimStats s = stats_;
  const poi_motion::LockstepStats& l = schedule_->stats();
  s.measurements_acked = l.acked;
  s.late_measurements = l.late_measurements;
  s.ack_waits = l.ack_waits;
  s.stale_commands = l.stale_commands;
  return s;
}


// ---------------------------------------------------------------------------
// Callbacks: lock, call one member.

void TableSimRos::on_command(const ros::MessageEvent<poi_motion::ForceCommand const>& ev) {
  guard_callback("table_sim", "command", &callback_errors_, [&] {
    // Wall-clock mode: the machine's loop must not wait for this thread (a
    // callback holding its lock while preempted delayed a tick by 1.4 ms), so
    // the command goes into a lock-free queue, taken at the loop's next tick.
    std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
    if (opt_.lockstep) lock.lock();
    // Like a drive on its fieldbus, one master: the controller's commands
    // only.  Anyone else's (a forged flood that races the controller for
    // the tick in flight) are counted and ignored.
    const std::string& from = ev.getPublisherName();
    if (commander_.empty()) {
      commander_ = opt_.controller_node.empty() ? from : ros::names::resolve(opt_.controller_node);
      ROS_INFO("table_sim: commands are taken from %s only", commander_.c_str());
    }
    if (from == commander_ && !opt_.lockstep) {
      const poi_motion::ForceCommand& c = *ev.getConstMessage();
      command_q_->push({c.tick, c.force_n, c.camera_roi_m});  // full: counted
      return;
    }
    if (from != commander_) {
      if (!opt_.lockstep) lock.lock();
      ++stats_.foreign_commands;
      if (due(&last_foreign_warning_)) {
        ROS_WARN("table_sim: ignored a command from %s (commands are taken from %s only; %llu ignored so far)",
                 from.c_str(), commander_.c_str(), static_cast<unsigned long long>(stats_.foreign_commands));
      }
      return;
    }
    handle_command(*ev.getConstMessage());
  });
}

void TableSimRos::on_ack(const std_msgs::UInt64::ConstPtr& msg) {
  guard_callback("table_sim", "ack", &callback_errors_, [&] {
    if (!opt_.lockstep) {  // taken by the loop (no lock it would wait for)
      ack_in_.store(msg->data, std::memory_order_release);
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    handle_ack(msg->data);
  });
}

void TableSimRos::on_ack_timeout(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  handle_ack_timeout();
}

void TableSimRos::on_start_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  poll_peers();
}

bool TableSimRos::on_wall_tick(void* self, std::uint64_t n, double lateness_s) {
  TableSimRos& t = *static_cast<TableSimRos*>(self);
  bool go_on = false;
  guard_callback("table_sim", "wall tick", &t.callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(t.mutex_);
    if (!t.controller_answered_) {
      // Tick 0 is held until the controller answers it (its first samples
      // could be lost while its connection comes up, and a controller that
      // began its job on a later tick would end its last die after the
      // machine's last tick): sent every 5 ms, the others wait.
      CommandIn in{};
      while (t.command_q_->pop(in)) {
        if (in.tick != 0) continue;
        poi_motion::ForceCommand c;
        c.tick = in.tick;
        c.force_n = in.force_n;
        c.camera_roi_m = in.camera_roi_m;
        t.handle_command(c);
        t.controller_answered_ = true;
        // The machine ticks from now on: tick k is stamped when it runs (the
        // hold is not in the stamps of the ticks after it; tick 0's sample
        // keeps the time it was taken).
        t.start_ros_ = ros::Time::now();
        ROS_INFO("table_sim: the controller answered tick 0 (sent %llu times); ticking",
                 static_cast<unsigned long long>(t.tick0_sent_));
      }
      if (!t.controller_answered_ && n % kTick0ResendTicks == 0) {
        t.publish_encoder(ros::Time(0.0));  // tick 0 (begun by start_run)
        ++t.tick0_sent_;
      }
    } else {
      t.wall_tick(lateness_s);
    }
    go_on = t.lifecycle_->phase() == poi_motion::RunLifecycle::Phase::kRunning;
  });
  return go_on;
}

void TableSimRos::on_shutdown_timer(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  // With a recorder, the bag is closed before the run ends, and the evaluator
  // has scored every die and written its report (or we give up after
  // ~recorder_close_timeout_s and say so).
  switch (lifecycle_->poll_end(wall_now_s())) {
    case poi_motion::RunLifecycle::End::kWait:
      return;
    case poi_motion::RunLifecycle::End::kTimedOut:
      ROS_ERROR("table_sim: no word from %s within %g s; shutting down anyway", lifecycle_->missing().c_str(),
                opt_.recorder_close_timeout_s);
      break;
    case poi_motion::RunLifecycle::End::kShutdown:
      break;
  }
  ros::requestShutdown();  // idempotent: the repeats until the process ends are harmless
}

void TableSimRos::on_vision_measurement(const poi_motion::VisionMeasurement::ConstPtr&) {
  guard_callback("table_sim", "vision_measurement", &callback_errors_, [&] {
    if (!opt_.lockstep) {  // taken by the loop
      vision_answered_.store(true, std::memory_order_release);
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    consecutive_late_ = 0;  // a vision node answers: frames are waited for again
  });
}

void TableSimRos::on_command_watch(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!opt_.lockstep || lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kRunning ||
      schedule_->phase() != poi_motion::LockstepScheduler::Phase::kWaitingForCommand) {
    return;
  }
  const double waited_s = (ros::WallTime::now() - encoder_out_wall_).toSec();
  if (waited_s < opt_.command_wait_s) return;
  ++stats_.command_timeouts;
  if (!encoder_resent_) {
    // The controller may have missed the sample (it was not listening yet):
    // once more, the same sample.
    encoder_resent_ = true;
    ROS_WARN("table_sim: tick %lld: no command after %g s; the encoder sample again (%llu command timeouts so far)",
             static_cast<long long>(k_), waited_s, static_cast<unsigned long long>(stats_.command_timeouts));
    publish_encoder(tick_stamp(k_));
    return;
  }
  // Lost for good: the drive applies 0 N for the tick and the run goes on
  // (no longer the single-process one; said in /diagnostics).
  ROS_ERROR("table_sim: tick %lld: still no command after %g s: 0 N and on (%llu command timeouts so far)",
            static_cast<long long>(k_), waited_s, static_cast<unsigned long long>(stats_.command_timeouts));
  if (schedule_->command(static_cast<std::uint64_t>(k_)) == poi_motion::LockstepScheduler::Command::kStale) return;
  if (end_tick(0.0, false, 0)) {
    finish();
    return;
  }
  begin_tick(k_ + 1);
  try_advance();
}

void TableSimRos::on_pace_timer(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  schedule_->pace_fired();
  try_advance();
}

void TableSimRos::on_recorder_ready(const std_msgs::Bool::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  recorder_ready_ = recorder_ready_ || msg->data;
}

void TableSimRos::on_evaluator_ready(const std_msgs::Bool::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  evaluator_ready_ = evaluator_ready_ || msg->data;
}

void TableSimRos::on_evaluation_done(const std_msgs::UInt64::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  lifecycle_->closed(evaluator_closer_);
  ROS_INFO("table_sim: the evaluator scored %llu dies", static_cast<unsigned long long>(msg->data));
}

void TableSimRos::on_recorder_closed(const std_msgs::UInt64::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  lifecycle_->closed(recorder_closer_);
  ROS_INFO("table_sim: the recorder closed its bag (%llu messages)", static_cast<unsigned long long>(msg->data));
}

// ---------------------------------------------------------------------------
// Start.

std::vector<bool> TableSimRos::peers_present() const {
  std::vector<bool> p = {encoder_pub_.getNumSubscribers() > 0, command_sub_.getNumPublishers() > 0,
                         ack_sub_.getNumPublishers() > 0};
  if (full_) {
    p.push_back(image_pub_.getNumSubscribers() > 0);
    p.push_back(vision_watch_sub_.getNumPublishers() > 0);
    p.push_back(release_pub_.getNumSubscribers() > 0);
  } else {
    p.push_back(measurement_pub_.getNumSubscribers() > 0);
  }
  if (opt_.wait_for_evaluator) p.push_back(evaluator_ready_ && truth_pub_.getNumSubscribers() > 0);
  if (opt_.wait_for_recorder) p.push_back(recorder_ready_);
  return p;
}

void TableSimRos::poll_peers() {
  using Start = poi_motion::RunLifecycle::Start;
  if (lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kWaitingForPeers) {
    start_timer_.stop();
    return;
  }
  switch (lifecycle_->poll_start(peers_present(), wall_now_s())) {
    case Start::kWait:
      if (due(&last_start_info_)) ROS_INFO("table_sim: waiting for %s", lifecycle_->missing().c_str());
      return;
    case Start::kStart:
      start_timer_.stop();
      start_run();
      return;
    case Start::kStartWithout:
      start_timer_.stop();
      ROS_WARN("table_sim: starting after %g s without %s: measurements may arrive late", opt_.start_timeout_s,
               lifecycle_->missing().c_str());
      start_run();
      return;
    case Start::kGiveUp:
      start_timer_.stop();
      ROS_FATAL("table_sim: no controller after %g s (missing %s); giving up", opt_.start_timeout_s,
                lifecycle_->missing().c_str());
      failed_ = true;
      if (opt_.shutdown_when_done) ros::requestShutdown();
      return;
  }
}

// ---------------------------------------------------------------------------
// The run.

void TableSimRos::start_run() {
  ROS_INFO("table_sim: peers connected, tick 0 (%lld ticks to run)", static_cast<long long>(total_ticks_));
  start_wall_ = ros::WallTime::now();
  start_ros_ = ros::Time::now();  // the wall clock in this mode (lock-step stamps are k h)
  schedule_->start(start_wall_.toSec());
  begin_tick(0);
  if (opt_.lockstep) {
    try_advance();
    return;
  }
  // Tick 0's encoder goes out from the loop's first period, so the samples
  // come at h from the first (the thread's start is not a gap in them), and
  // again until the controller answers it.
  poi_motion::RealtimeOptions ro;
  ro.period_s = sc_.h_encoder_s;
  ro.priority = opt_.rt_priority;
  ro.cpu = opt_.rt_cpu;
  ro.thread_name = "poi_sim_loop";
  ro.lock_memory = opt_.rt_lock_memory;
  ro.periods = 0;  // until the run ends (tick 0 waits for its answer; then each ends its tick and starts the next)
  rt_ = std::make_unique<poi_motion::RealtimeLoop>(ro);
  rt_thread_ = std::thread([this] {
    const poi_motion::RealtimeGrant g = rt_->run(&TableSimRos::on_wall_tick, this);
    if (!g.notes.empty()) ROS_WARN("table_sim: real-time loop, best effort where refused: %s", g.notes.c_str());
  });
}

ros::Time TableSimRos::tick_stamp(std::int64_t k) const {
  if (opt_.lockstep) return ros::Time(static_cast<double>(k) * sc_.h_encoder_s);
  return start_ros_ + ros::Duration(static_cast<double>(k) * sc_.h_encoder_s);
}

void TableSimRos::begin_tick(std::int64_t k) {
  poi_motion::SimulatedMachine& m = *machine_;
  k_ = k;
  if (opt_.lockstep) schedule_->begin_tick(k);
  m.begin_tick(k);
  const ros::Time stamp = tick_stamp(k);
  const poi_motion::Capture cap = m.capture(camera_roi_m_, frame_);
  if (cap.captured) {
    ++frames_captured_;
    // A frame nobody would localise is not published (nor waited for): the
    // controller runs on the encoder meanwhile and says so in its
    // diagnostics.  Only published frames are numbered, so the controller's
    // count of measurements stays comparable when a vision node comes back.
    // A vision node killed without a word (SIGKILL) stays listed by the
    // master: after kMaxConsecutiveLate frames written off in a row it is
    // taken as gone, and only every kProbeEvery-th frame is published, not
    // waited for (counted lost at once), until a measurement comes again.
    const bool listed = !full_ || vision_watch_sub_.getNumPublishers() > 0;
    const bool silent = full_ && consecutive_late_ >= kMaxConsecutiveLate;
    const bool probe = listed && silent && frames_captured_ % kProbeEvery == 0;
    const bool vision_up = listed && !silent;
    poi_motion::VisionMeasurement::Ptr held;
    if (vision_up || probe) {
      if (publish_frame(cap, stamp, &held)) {
        ++stats_.measurements_published;
        if (probe) {
          ++stats_.probe_frames;
          schedule_->write_off(1);
        }
        if (!in_flight_.push(cap.release_tick, {stats_.measurements_published, cap.capture_tick, held, probe})) {
          // Released never: written off after ack_timeout_s like a lost one.
          ROS_ERROR("table_sim: tick %lld: more than 256 measurements in flight; one dropped",
                    static_cast<long long>(k));
        }
      }
    } else {
      ++stats_.frames_without_vision;
    }
    if (vision_up != vision_was_up_) {
      ROS_WARN("table_sim: tick %lld: %s", static_cast<long long>(k),
               vision_up ? "a vision node is back; frames are published and waited for again"
               : listed  ? "the vision node is listed but silent: every 10th frame is published, none waited for"
                         : "no vision node: frames are neither published nor waited for");
      vision_was_up_ = vision_up;
    }
  }
  // Released by now, in capture order: the synthetic measurement goes out, the
  // vision node is told to report the frame; the controller must hold
  // everything up to the latest of them (measurements travel in order).
  in_flight_.release(k, [this](const InFlight& f) {
    if (!f.probe) schedule_->require_acks(f.seq);
    if (f.synthetic) {
      measurement_pub_.publish(f.synthetic);
    } else {
      auto r = boost::make_shared<std_msgs::Time>();
      r->data = tick_stamp(f.capture_tick);
      release_pub_.publish(r);
    }
  });
  publish_truth(stamp);
}

void TableSimRos::try_advance() {
  using Advance = poi_motion::LockstepScheduler::Advance;
  if (!opt_.lockstep || lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kRunning) return;
  switch (schedule_->advance(wall_now_s())) {
    case Advance::kWait:
      return;
    case Advance::kArmAckTimer:
      ack_timer_.stop();  // a one-shot timer re-arms only through stop() + start()
      ack_timer_.start();
      return;
    case Advance::kArmPaceTimer:
      pace_timer_.setPeriod(ros::WallDuration(schedule_->pace_delay_s()));
      pace_timer_.stop();
      pace_timer_.start();
      return;
    case Advance::kPublishEncoder:
      encoder_out_wall_ = ros::WallTime::now();
      encoder_resent_ = false;
      publish_encoder(tick_stamp(k_));
      return;
  }
}

void TableSimRos::publish_encoder(const ros::Time& clock) {
  poi_motion::SimulatedMachine& m = *machine_;
  if (use_sim_time_ && k_ % opt_.clock_every_n_ticks == 0) {
    auto c = boost::make_shared<rosgraph_msgs::Clock>();
    c->clock = clock;
    clock_pub_.publish(c);
  }
  auto e = boost::make_shared<poi_motion::EncoderSample>();
  e->header.stamp = tick_stamp(k_);
  e->header.frame_id = kWorldFrame;
  e->tick = static_cast<std::uint64_t>(k_);
  e->position_m = m.encoder();
  // The accelerometer has a random stream of its own, which run_closed_loop
  // draws only when it records a series (poi_run --json does not): off by default.
  encoder_pub_.publish(e);
  publish_tf(e->position_m, e->header.stamp);
  if (opt_.publish_accelerometer) {
    auto a = boost::make_shared<poi_motion::AccelerometerSample>();
    a->header.stamp = e->header.stamp;
    a->header.frame_id = "poi";
    a->tick = e->tick;
    a->acceleration_m_per_s2 = m.accelerometer();
    accel_pub_.publish(a);
  }
}

void TableSimRos::handle_ack(std::uint64_t count) {
  // The peer cannot have received more than was sent to it: a larger count
  // is a lie (or counts forged measurements), taken as everything sent.
  if (count > stats_.measurements_published) {
    count = stats_.measurements_published;
    ++stats_.acks_beyond;
    if (due(&last_stale_warning_)) {
      ROS_WARN("table_sim: an ack of %llu measurements, more than were sent; taken as all of them (%llu so far)",
               static_cast<unsigned long long>(count), static_cast<unsigned long long>(stats_.acks_beyond));
    }
  }
  schedule_->acked(count);
  try_advance();
}

void TableSimRos::handle_ack_timeout() {
  const std::uint64_t late = schedule_->ack_timeout(wall_now_s());
  if (late > 0) ++consecutive_late_;
  if (late > 0 && due(&last_late_warning_)) {
    ROS_WARN("table_sim: tick %lld: no ack for %llu measurement(s) after %g s; going on (%llu late so far; "
             "the run is no longer the single-process one)",
             static_cast<long long>(k_), static_cast<unsigned long long>(late), opt_.ack_timeout_s,
             static_cast<unsigned long long>(schedule_->stats().late_measurements));
  }
  try_advance();
}

void TableSimRos::handle_command(const poi_motion::ForceCommand& cmd) {
  if (!opt_.lockstep) {
    // Only an answer to a tick already published (a forged future tick would
    // hold its force past the watchdog).
    if (k_ < 0 || cmd.tick > static_cast<std::uint64_t>(k_)) {
      ++stats_.rejected_commands;
      if (due(&last_stale_warning_)) {
        ROS_WARN("table_sim: refused a command for tick %llu (latest tick published: %lld; %llu refused so far)",
                 static_cast<unsigned long long>(cmd.tick), static_cast<long long>(k_),
                 static_cast<unsigned long long>(stats_.rejected_commands));
      }
      return;
    }
    if (have_command_ && cmd.tick < last_command_.tick) return;  // an older one, overtaken
    last_command_ = cmd;
    have_command_ = true;
    return;
  }
  const bool encoder_out = schedule_->phase() == poi_motion::LockstepScheduler::Phase::kWaitingForCommand;
  if (schedule_->command(cmd.tick) == poi_motion::LockstepScheduler::Command::kStale) {
    if (due(&last_stale_warning_)) {
      ROS_WARN("table_sim: ignored a command for tick %llu (tick in flight: %lld, %s)",
               static_cast<unsigned long long>(cmd.tick), static_cast<long long>(k_),
               encoder_out ? "its encoder is out" : "its encoder is not out yet");
    }
    try_advance();
    return;
  }
  take_roi(cmd.camera_roi_m);
  if (end_tick(cmd.force_n, true, cmd.tick)) {
    finish();
    return;
  }
  begin_tick(k_ + 1);
  try_advance();
}

void TableSimRos::wall_tick(double lateness_s) {
  if (lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kRunning) return;
  // What the callbacks left: the commands in order, the latest ack, a vision node's sign of life.
  CommandIn in{};
  while (command_q_->pop(in)) {
    poi_motion::ForceCommand c;
    c.tick = in.tick;
    c.force_n = in.force_n;
    c.camera_roi_m = in.camera_roi_m;
    handle_command(c);
  }
  stats_.commands_dropped = command_q_->dropped();
  const std::uint64_t acks = ack_in_.load(std::memory_order_acquire);
  if (acks != last_ack_in_) {
    last_ack_in_ = acks;
    handle_ack(acks);
  }
  if (vision_answered_.exchange(false, std::memory_order_acq_rel)) consecutive_late_ = 0;
  stats_.max_timer_lateness_s = std::max(stats_.max_timer_lateness_s, lateness_s);
  if (lateness_s > sc_.h_encoder_s) ++stats_.late_ticks;
  // The command of the tick in flight, or the latest one held for at most
  // ~command_timeout_ticks (the drive's watchdog: then 0 N).
  double force_n = 0.0;
  const bool fresh = have_command_ && static_cast<std::int64_t>(last_command_.tick) + opt_.command_timeout_ticks >= k_;
  if (fresh) {
    force_n = last_command_.force_n;
    take_roi(last_command_.camera_roi_m);
  } else if (have_command_) {
    ++stats_.watchdog_ticks;
    if (due(&last_bad_force_warning_)) {
      ROS_ERROR("table_sim: tick %lld: no command for %lld ticks (watchdog %d): 0 N (%llu ticks so far)",
                static_cast<long long>(k_), static_cast<long long>(k_ - static_cast<std::int64_t>(last_command_.tick)),
                opt_.command_timeout_ticks, static_cast<unsigned long long>(stats_.watchdog_ticks));
    }
  }
  if (!have_command_ || static_cast<std::int64_t>(last_command_.tick) != k_) ++stats_.missed_commands;
  if (end_tick(force_n, have_command_, have_command_ ? last_command_.tick : 0)) {
    finish();
    return;
  }
  begin_tick(k_ + 1);
  publish_encoder(ros::Time((ros::WallTime::now() - start_wall_).toSec()));  // /clock, if any: wall time since tick 0
}

bool TableSimRos::end_tick(double force_n, bool have_command, std::uint64_t command_tick) {
  poi_motion::SimulatedMachine& m = *machine_;
  const std::size_t kk = static_cast<std::size_t>(k_ % ticks_per_die_);
  if (!std::isfinite(force_n)) {
    ++stats_.bad_commands;
    if (due(&last_bad_force_warning_)) {
      ROS_ERROR("table_sim: tick %lld: non-finite force %g N; applying 0 N (%llu so far)",
                static_cast<long long>(k_), force_n, static_cast<unsigned long long>(stats_.bad_commands));
    }
    force_n = 0.0;
  }
  m.apply_force(force_n);  // the amplifier clamps to its own limit
  stats_.amplifier_clamps = m.amplifier_clamps();
  stats_.limit_switch_ticks = m.limit_switch_ticks();
  ++stats_.ticks_done;
  if (applied_pub_.getNumSubscribers() > 0) {
    auto a = boost::make_shared<poi_motion::AppliedForce>();
    a->header.stamp = tick_stamp(k_);
    a->header.frame_id = kWorldFrame;
    a->tick = static_cast<std::uint64_t>(k_);
    a->force_n = force_n;
    a->have_command = have_command;
    a->command_tick = command_tick;
    a->missed_commands = stats_.missed_commands;
    applied_pub_.publish(a);
  }
  const bool last_tick = k_ + 1 >= total_ticks_;
  if (static_cast<int>(kk) == ticks_per_die_ - 1) {
    publish_diagnostics();
  }
  return last_tick;
}

void TableSimRos::publish_diagnostics() {
  const TableSimStats counts = current_stats();
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion table_sim";
  st.hardware_id = "poi_motion";
  st.values.push_back(diag_kv("ticks done", static_cast<std::uint64_t>(counts.ticks_done)));
  st.values.push_back(diag_kv("ticks total", static_cast<std::uint64_t>(total_ticks_)));
  st.values.push_back(diag_kv("missed commands", counts.missed_commands));
  st.values.push_back(diag_kv("stale commands", counts.stale_commands));
  st.values.push_back(diag_kv("non-finite commands", counts.bad_commands));
  st.values.push_back(diag_kv("measurements published", counts.measurements_published));
  st.values.push_back(diag_kv("late measurements", counts.late_measurements));
  st.values.push_back(diag_kv("frames without vision", counts.frames_without_vision));
  st.values.push_back(diag_kv("probe frames", counts.probe_frames));
  st.values.push_back(diag_kv("command timeouts", counts.command_timeouts));
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  st.values.push_back(diag_kv("refused commands", counts.rejected_commands));
  st.values.push_back(diag_kv("watchdog ticks", counts.watchdog_ticks));
  st.values.push_back(diag_kv("amplifier clamps", counts.amplifier_clamps));
  st.values.push_back(diag_kv("limit switch ticks", counts.limit_switch_ticks));
  st.values.push_back(diag_kv("commands from another node", counts.foreign_commands));
  st.values.push_back(diag_kv("acks beyond the measurements sent", counts.acks_beyond));
  st.values.push_back(diag_kv("refused ROI requests", counts.bad_rois));
  st.values.push_back(diag_kv("mode", opt_.lockstep ? "lock-step" : "wall clock"));
  if (!opt_.lockstep) {
    st.values.push_back(diag_kv("late ticks (> one period)", counts.late_ticks));
    st.values.push_back(diag_kv("commands dropped (queue full)", counts.commands_dropped));
    st.values.push_back(diag_kv("worst tick lateness [us]", counts.max_timer_lateness_s * 1e6));
  }
  std::ostringstream msg;
  const auto add = [&msg](std::uint64_t n, const char* what) {
    if (n > 0) msg << (msg.tellp() > 0 ? "; " : "") << n << " " << what;
  };
  add(counts.missed_commands, "commands missed (the previous force held)");
  add(counts.bad_commands, "non-finite commands (0 N applied)");
  add(counts.late_measurements, "measurements late (written off)");
  add(counts.rejected_commands, "commands refused (for a tick not yet published)");
  add(counts.watchdog_ticks, "ticks at 0 N by the watchdog (no fresh command)");
  add(counts.amplifier_clamps, "forces clamped by the amplifier");
  add(counts.limit_switch_ticks, "ticks a limit switch cut the force");
  add(counts.foreign_commands, "commands from another node than the controller (ignored)");
  add(counts.acks_beyond, "acks beyond the measurements sent (clamped)");
  add(counts.bad_rois, "camera ROI requests refused");
  add(counts.command_timeouts, "lock-step command timeouts (encoder resent, then 0 N)");
  st.level = msg.tellp() > 0 ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  st.message = msg.tellp() > 0 ? msg.str() : "every command on time";
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = tick_stamp(k_ + 1);
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
}

void TableSimRos::finish() {
  // The end state after the last force (the last die's SSE), as one more truth.
  k_ = total_ticks_;
  publish_truth(tick_stamp(k_), /*end_of_run=*/true);
  const ros::WallTime now = ros::WallTime::now();
  lifecycle_->finish(now.toSec());
  stats_.wall_time_s = (now - start_wall_).toSec();
  ack_timer_.stop();
  log_table();
  if (opt_.shutdown_when_done) {
    // Repeats: with a recorder it waits for recorder/closed.
    shutdown_timer_ = nh_.createWallTimer(ros::WallDuration(kShutdownGraceS), &TableSimRos::on_shutdown_timer, this);
  }
}

// ---------------------------------------------------------------------------
// Output.

bool TableSimRos::publish_frame(const poi_motion::Capture& cap, const ros::Time& stamp,
                                poi_motion::VisionMeasurement::Ptr* held) {
  if (full_) {
    // The ROI as a window of the sensor: its centre pixel n = roi_center / p
    // from the optical axis (whole pixels: the machine placed it so).
    const double p = sc_.camera.pixel_m;
    const long long n = std::llround((cap.roi_center_m - kCameraX) / p);
    const long long w = sc_.camera.width_px, hgt = sc_.camera.height_px;
    const long long x_offset = n + static_cast<long long>(kSensorPx / 2) - w / 2;
    if (x_offset < 0 || x_offset + w > static_cast<long long>(kSensorPx)) {
      ++stats_.frames_off_sensor;
      return false;
    }
    auto info = boost::make_shared<sensor_msgs::CameraInfo>();
    info->header.stamp = stamp;
    info->header.frame_id = kCameraFrame;
    info->width = kSensorPx;
    info->height = kSensorPx;
    info->distortion_model = "plumb_bob";
    info->D.assign(5, 0.0);
    info->K = {1.0, 0.0, 0.5 * kSensorPx, 0.0, 1.0, 0.5 * kSensorPx, 0.0, 0.0, 1.0};
    info->R = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};
    info->P = {1.0, 0.0, 0.5 * kSensorPx, 0.0, 0.0, 1.0, 0.5 * kSensorPx, 0.0, 0.0, 0.0, 1.0, 0.0};
    info->roi.x_offset = static_cast<std::uint32_t>(x_offset);
    info->roi.y_offset = static_cast<std::uint32_t>(kSensorPx / 2 - hgt / 2);
    info->roi.width = static_cast<std::uint32_t>(w);
    info->roi.height = static_cast<std::uint32_t>(hgt);
    std_msgs::Header h;
    h.stamp = stamp;
    h.frame_id = kCameraFrame;
    image_pub_.publish(*cv_bridge::CvImage(h, sensor_msgs::image_encodings::MONO8, frame_).toImageMsg(), *info);
    return true;
  }
  auto d = boost::make_shared<poi_motion::VisionMeasurement>();
  d->header.stamp = stamp;
  d->header.frame_id = kCameraFrame;
  d->x_m = cap.synthetic_m - kCameraX;  // in the camera frame
  d->sigma_m = sc_.sigma_vision_m;
  d->status = poi_motion::VisionMeasurement::STATUS_FOUND;
  d->confidence = 1.0;
  *held = d;  // published at its release tick
  return true;
}

void TableSimRos::take_roi(double roi_m) {
  if (std::fabs(roi_m) <= 10.0) {
    camera_roi_m_ = roi_m;
    return;
  }
  ++stats_.bad_rois;
  if (due(&last_bad_force_warning_)) {
    ROS_WARN("table_sim: tick %lld: camera_roi_m = %g is not finite or outside [-10, 10] m: the camera stays at %g m "
             "(%llu refused so far)", static_cast<long long>(k_), roi_m, camera_roi_m_,
             static_cast<unsigned long long>(stats_.bad_rois));
  }
}

void TableSimRos::publish_tf(double encoder_m, const ros::Time& stamp) {
  // What the machine knows: the table where its encoder says it is (the
  // dies' true places are ground truth, on sim/truth only).
  if (k_ % opt_.tf_every_n_ticks != 0) return;
  tf_.clear();
  tf_.push_back(transform_x(stamp, kWorldFrame, kTableFrame, encoder_m));
  tf_broadcaster_->sendTransform(tf_);
}

void TableSimRos::publish_truth(const ros::Time& stamp, bool end_of_run) {
  if (truth_pub_.getNumSubscribers() == 0) return;
  const poi_motion::SimulatedMachine& m = *machine_;
  auto s = boost::make_shared<poi_motion::SimTruth>();
  s->header.stamp = stamp;
  s->header.frame_id = kWorldFrame;
  s->tick = static_cast<std::uint64_t>(k_);
  s->table_position_m = m.table_position_m();
  s->poi_velocity_m_per_s = m.poi_velocity_m_per_s();
  // The die under the camera (the machine's) and its neighbours: the
  // evaluator scores the die the controller says it placed.
  const int n = static_cast<int>(sc_.offsets_m.size());
  const int first = std::max(0, m.die() - 1), last = std::min(n - 1, m.die() + 1);
  const double t = static_cast<double>(k_) * sc_.h_encoder_s;
  s->first_die = first + 1;
  for (int j = first; j <= last; ++j) {
    s->die_position_m.push_back(m.die_position_m(j, t));
    s->die_offset_m.push_back(m.true_offset_m(j, t));
  }
  s->frames_captured = frames_captured_;
  s->end_of_run = end_of_run;
  truth_pub_.publish(s);
}

void TableSimRos::log_table() const {
  const TableSimStats counts = current_stats();
  std::ostringstream o;
  const double simulated_s = static_cast<double>(counts.ticks_done) * sc_.h_encoder_s;
  char line[256];
  std::snprintf(line, sizeof(line),
                "table_sim: %s, %s machine, seed %llu, %s: %.3f s simulated in %.3f s wall (%.2f x real time)\n",
                sc_.name.c_str(), poi_motion::to_string(sc_.machine), static_cast<unsigned long long>(seed_),
                opt_.lockstep ? "lock-step" : "wall clock", simulated_s, counts.wall_time_s,
                counts.wall_time_s > 0.0 ? simulated_s / counts.wall_time_s : 0.0);
  o << line;
  std::snprintf(line, sizeof(line),
                "  measurements: %llu published, %llu acked, %llu late, %llu frames dropped without a vision node; ack waits %llu; "
                "commands: %llu stale, %llu missed, %llu non-finite",
                static_cast<unsigned long long>(counts.measurements_published),
                static_cast<unsigned long long>(counts.measurements_acked),
                static_cast<unsigned long long>(counts.late_measurements),
                static_cast<unsigned long long>(counts.frames_without_vision),
                static_cast<unsigned long long>(counts.ack_waits),
                static_cast<unsigned long long>(counts.stale_commands),
                static_cast<unsigned long long>(counts.missed_commands),
                static_cast<unsigned long long>(counts.bad_commands));
  o << line;
  if (!opt_.lockstep) {
    std::snprintf(line, sizeof(line), "; worst tick-timer lateness %.3f ms", counts.max_timer_lateness_s * 1e3);
    o << line;
  }
  ROS_INFO("%s", o.str().c_str());
}

}  // namespace poi_motion_ros
