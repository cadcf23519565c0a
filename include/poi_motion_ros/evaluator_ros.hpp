// The evaluator of a simulated run (simulation only): it scores the die
// bonder against the simulator's ground truth, so neither the simulator nor
// the controller has to.  Per die of the controller's job, the first seed's
// metrics (experiment/metrics.hpp): SSE = |true die position - target| at the
// end of its iteration, MAE = mean |true - estimated| over it, settling time.
//
// Subscribes  controller/task (poi_motion/ControllerTask): which die the
//             controller placed from which tick, its target and iteration;
//             state_estimate (poi_motion/StateEstimate): the estimate z_hat per tick;
//             sim/truth (poi_motion/SimTruth): the true die positions per tick
//             and the end state after the last tick.
// Publishes   sim/trial_summary (poi_motion/TrialSummary, latched): one per die;
//             sim/evaluator_ready (std_msgs/Bool, latched): subscribed to all three
//             (the lock-step simulator waits for it before tick 0, so no tick goes
//             unscored);
//             sim/evaluation_done (std_msgs/UInt64, latched): the dies scored,
//             published once the job's last die is scored and ~report written.
// Parameters  the scenario (~scenario_file, ~machine, ~seed: the dies' offsets
//             Delta_i for the table and h_encoder for the metrics);
//             ~min_summary_subscribers (int in [0, 100], default 0): sim/evaluator_ready
//             also waits for this many subscribers of sim/trial_summary (a test or
//             a live display that must see every die; the recorder counts);
//             ~report (folder, optional): table.txt (per die beside the seed's
//             Table I when the scenario has it) and trial_summary.csv (SI units),
//             written by this node before sim/evaluation_done, so a report is
//             never short of a die however late anyone else subscribes.
//
// Scoring equals run_closed_loop's bit for bit (the same doubles through
// compute_die_metrics).  In wall-clock mode an estimate may never come (a
// publisher queue overflowed): a die is scored anyway one iteration after
// its end, or 1 s after the end of the run, its MAE then NaN (said, not
// hidden); a die without its truth is not scored and named on shutdown.
#pragma once

#include <atomic>

#include <ros/ros.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <std_msgs/Bool.h>
#include <std_msgs/UInt64.h>

#include "poi_motion/ControllerTask.h"
#include "poi_motion/SimTruth.h"
#include "poi_motion/StateEstimate.h"
#include "poi_motion/TrialSummary.h"
#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion_ros {

class EvaluatorRos {
 public:
  //! Not real-time safe.  Reads the parameters (throws poi_motion::ConfigError
  //! naming a bad one), subscribes and advertises.
  EvaluatorRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~EvaluatorRos();
  EvaluatorRos(const EvaluatorRos&) = delete;
  EvaluatorRos& operator=(const EvaluatorRos&) = delete;

  //! The dies scored so far, in order (safe from any thread).
  std::vector<poi_motion::TrialSummary> scored() const;

 private:
  struct Die {
    poi_motion::ControllerTask task;
    std::int64_t first = 0, ticks = 0;  //!< [first, first + ticks)
  };
  //! With no die pending: drops what is older than two iterations.
  template <class Map>
  void trim_idle(Map* m);
  static constexpr std::size_t kMaxBuffered = 4000000;  //!< ticks of truth or estimates kept (~8 min at 8 kHz)

  void on_task(const poi_motion::ControllerTask::ConstPtr& m);
  void on_estimate(const poi_motion::StateEstimate::ConstPtr& m);
  void on_truth(const poi_motion::SimTruth::ConstPtr& m);
  void on_ready_poll(const ros::WallTimerEvent&);
  //! Scores every pending die whose data are complete, in job order; with
  //! `force`, also those that never will be (a missing estimate makes MAE NaN).
  void score_ready(bool force = false);
  void on_grace(const ros::WallTimerEvent&);
  //! The true world x of job die `die` (1-based) at tick k; false if unknown.
  bool true_position(std::int64_t k, std::uint32_t die, double* x) const;
  void write_report() const;

  ros::NodeHandle nh_, pnh_;
  poi_motion::Scenario sc_;
  std::string report_;
  int min_summary_subscribers_ = 0;

  mutable std::mutex mutex_;
  std::vector<Die> pending_;                                 //!< tasks not yet scored, in job order
  std::map<std::int64_t, double> z_hat_;                     //!< tick -> estimate
  std::map<std::int64_t, poi_motion::SimTruth::ConstPtr> truth_;  //!< tick -> truth
  std::vector<poi_motion::TrialSummary> scored_;
  std::uint64_t dropped_ = 0;                                //!< buffered ticks dropped (over kMaxBuffered)
  bool done_ = false;

  ros::Publisher summary_pub_, ready_pub_, done_pub_;
  ros::Subscriber task_sub_, estimate_sub_, truth_sub_;
  ros::WallTimer ready_timer_, grace_timer_;
  bool end_seen_ = false;  //!< the end-of-run truth arrived
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
