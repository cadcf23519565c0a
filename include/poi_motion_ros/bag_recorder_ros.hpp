// Records a run into a rosbag without losing a message at 8 kHz.
//
// `rosbag record` subscribes when it gets round to it, so the first ticks of a
// lock-step run (which lasts well under a second of wall time) were gone
// before it listened, and on shutdown what was still queued was lost.  This
// component is part of the run instead:
//
// Subscribes  every topic in ~topics (any type: topic_tools::ShapeShifter),
//             with a queue that never overflows in one run (~queue_size).
// Publishes   recorder/ready (std_msgs/Bool, latched) once every topic in
//             ~wait_for has a publisher connected: the simulator's tick 0
//             waits for it (its ~wait_for_recorder), so nothing is missed;
//             recorder/closed (std_msgs/UInt64, latched: messages written) when
//             the bag is closed: the simulator holds its shutdown for it.
// Closing     after the last ~close_after message (trial_summary, or learning_summary
//             of a learning run: the one with last = true) and ~quiet_s of wall
//             time without a message; or on destruction (Ctrl-C): a partial
//             run still leaves a valid bag with everything received.
// Parameters  ~bag (output path, required; its folder is created), ~topics
//             (list of names, required), ~wait_for (list, default: ~topics),
//             ~queue_size (int in [1, 1e8], default 1e6), ~quiet_s (default 0.5).
//
// Messages are written at their receipt time (the simulated clock in
// lock-step; never earlier than ros::TIME_MIN), in the order they arrive.
//
// Threading: callbacks lock one mutex, so a multi-threaded queue is safe.
#pragma once

#include <atomic>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <ros/ros.h>
#include <rosbag/bag.h>
#include <topic_tools/shape_shifter.h>

namespace poi_motion_ros {

class BagRecorderRos {
 public:
  //! Not real-time safe.  Reads and validates the parameters, opens the bag,
  //! subscribes.  Throws (ConfigError, rosbag::BagException) naming the
  //! parameter or the file.
  BagRecorderRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  //! Closes the bag (if still open) with everything received so far.
  ~BagRecorderRos();

  BagRecorderRos(const BagRecorderRos&) = delete;
  BagRecorderRos& operator=(const BagRecorderRos&) = delete;

  //! Messages written per topic so far.
  std::map<std::string, std::uint64_t> counts() const;

 private:
  void on_message(const std::string& topic, const ros::MessageEvent<topic_tools::ShapeShifter const>& ev);
  void on_poll(const ros::WallTimerEvent&);
  void close_bag();
  std::uint64_t write_errors_ = 0;  //!< writes that failed (the recording stopped at the first)
  bool failed_ = false;             //!< the recording stopped on an error  //!< with mutex_ held

  ros::NodeHandle nh_;
  ros::NodeHandle pnh_;
  std::string path_;
  std::vector<std::string> topics_;    //!< resolved names
  std::vector<std::string> wait_for_;  //!< resolved names
  double quiet_s_ = 0.5;
  std::string summary_topic_;          //!< resolved trial_summary

  std::vector<ros::Subscriber> subs_;
  ros::Subscriber evaluation_done_sub_;  //!< sim/evaluation_done: the run is over (also when it ended early)
  ros::Publisher ready_pub_;
  ros::Publisher closed_pub_;
  ros::WallTimer poll_timer_;
  ros::Publisher diagnostics_pub_;
  ros::WallTime last_diagnostics_;
  void publish_diagnostics();  //!< with mutex_ held

  mutable std::mutex mutex_;  //!< guards everything below
  //! The bag; released (not destroyed) when closing it failed: rosbag's
  //! destructor would close it again and throw out of a destructor, which
  //! aborts the process (and the nodelet manager with it).
  std::unique_ptr<rosbag::Bag> bag_;
  bool open_ = false;
  bool ready_ = false;
  bool run_over_ = false;     //!< the last trial_summary was received
  ros::WallTime last_message_;
  std::map<std::string, std::uint64_t> counts_;
  std::uint64_t total_ = 0;
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
