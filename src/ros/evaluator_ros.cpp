#include "poi_motion_ros/evaluator_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <boost/make_shared.hpp>

#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr std::size_t kQueue = 100000;  // the simulator does not wait for this node per tick
constexpr double kReadyPollS = 0.005;
}  // namespace

EvaluatorRos::EvaluatorRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  sc_ = load_scenario_from_params(pnh_);
  report_ = optional_param<std::string>(pnh_, "report", "", "a folder path");
  min_summary_subscribers_ = optional_param(pnh_, "min_summary_subscribers", 0, "an integer", 0, 100);
  if (!report_.empty()) std::filesystem::create_directories(report_);  // fails now, not after the run
  summary_pub_ = nh_.advertise<poi_motion::TrialSummary>("sim/trial_summary", 1000, /*latch=*/true);
  ready_pub_ = nh_.advertise<std_msgs::Bool>("sim/evaluator_ready", 1, /*latch=*/true);
  done_pub_ = nh_.advertise<std_msgs::UInt64>("sim/evaluation_done", 1, /*latch=*/true);
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  task_sub_ = nh_.subscribe("controller/task", 1000, &EvaluatorRos::on_task, this, hints);
  estimate_sub_ = nh_.subscribe("state_estimate", kQueue, &EvaluatorRos::on_estimate, this, hints);
  truth_sub_ = nh_.subscribe("sim/truth", kQueue, &EvaluatorRos::on_truth, this, hints);
  ready_timer_ = nh_.createWallTimer(ros::WallDuration(kReadyPollS), &EvaluatorRos::on_ready_poll, this);
}

EvaluatorRos::~EvaluatorRos() {
  ready_timer_.stop();
  task_sub_.shutdown();
  estimate_sub_.shutdown();
  truth_sub_.shutdown();
  std::lock_guard<std::mutex> lock(mutex_);
  for (const Die& d : pending_) {
    ROS_WARN("evaluator: die %u (from tick %lld) was never scored: its truth or estimates did not all arrive",
             d.task.die, static_cast<long long>(d.first));
  }
}

std::vector<poi_motion::TrialSummary> EvaluatorRos::scored() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return scored_;
}

void EvaluatorRos::on_ready_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  // Ready once the three inputs have their publishers connected.
  if (task_sub_.getNumPublishers() == 0 || estimate_sub_.getNumPublishers() == 0 || truth_sub_.getNumPublishers() == 0 ||
      summary_pub_.getNumSubscribers() < static_cast<std::uint32_t>(min_summary_subscribers_))
    return;
  ready_timer_.stop();
  std_msgs::Bool b;
  b.data = true;
  ready_pub_.publish(b);
}

void EvaluatorRos::on_task(const poi_motion::ControllerTask::ConstPtr& m) {
  guard_callback("evaluator", "task", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    Die d;
    d.task = *m;
    d.first = static_cast<std::int64_t>(m->tick);
    d.ticks = std::llround(m->iteration_s / sc_.h_encoder_s);
    if (!(d.ticks > 0) || m->die == 0) {
      ROS_WARN_THROTTLE(1.0, "evaluator: controller/task for die %u with iteration %g s: not scored", m->die,
                        m->iteration_s);
      return;
    }
    pending_.push_back(d);
    score_ready();
  });
}

void EvaluatorRos::on_estimate(const poi_motion::StateEstimate::ConstPtr& m) {
  guard_callback("evaluator", "estimate", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (z_hat_.size() >= kMaxBuffered) {
      z_hat_.erase(z_hat_.begin());
      ++dropped_;
    }
    z_hat_[static_cast<std::int64_t>(m->tick)] = m->z_hat_m;
    trim_idle(&z_hat_);
    score_ready();
  });
}

void EvaluatorRos::on_truth(const poi_motion::SimTruth::ConstPtr& m) {
  guard_callback("evaluator", "truth", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (truth_.size() >= kMaxBuffered) {
      truth_.erase(truth_.begin());
      ++dropped_;
    }
    truth_[static_cast<std::int64_t>(m->tick)] = m;
    trim_idle(&truth_);
    if (m->end_of_run && !end_seen_) {
      end_seen_ = true;
      grace_timer_ = nh_.createWallTimer(ros::WallDuration(1.0), &EvaluatorRos::on_grace, this, /*oneshot=*/true);
    }
    score_ready();
  });
}

template <class Map>
void EvaluatorRos::trim_idle(Map* m) {
  // No die waiting to be scored (the job is held by a supervisor fault, or
  // done): keep two iterations' ticks, enough for a task that comes after
  // the first samples of its die, not the whole run (a held job made the
  // process grow by 3 MB/s in a wall-clock soak).
  if (!pending_.empty() || m->empty()) return;
  const std::int64_t keep_from = m->rbegin()->first - 2 * static_cast<std::int64_t>(sc_.ticks_per_iteration());
  m->erase(m->begin(), m->lower_bound(keep_from));
}

bool EvaluatorRos::true_position(std::int64_t k, std::uint32_t die, double* x) const {
  const auto it = truth_.find(k);
  if (it == truth_.end()) return false;
  const poi_motion::SimTruth& t = *it->second;
  const std::int64_t i = static_cast<std::int64_t>(die) - t.first_die;
  if (i < 0 || i >= static_cast<std::int64_t>(t.die_position_m.size())) return false;
  *x = t.die_position_m[static_cast<std::size_t>(i)];
  return true;
}

void EvaluatorRos::on_grace(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  score_ready(/*force=*/true);
  if (done_) return;
  // The run ended before the job's last die (the controller stopped placing
  // dies: a supervisor fault, or a cancelled job): the report has the dies
  // that were placed, and the run is over for everyone waiting on it.
  done_ = true;
  ROS_WARN("evaluator: the run ended after %zu scored dies, before the job's last (see controller/supervisor)",
           scored_.size());
  write_report();
  std_msgs::UInt64 n;
  n.data = scored_.size();
  done_pub_.publish(n);
}

void EvaluatorRos::score_ready(bool force) {
  while (!pending_.empty()) {
    const Die& d = pending_.front();
    const std::int64_t end = d.first + d.ticks;
    // Complete: the estimate of every tick, the truth of every tick and the end state.
    double z_end = 0.0;
    if (!true_position(end, d.task.die, &z_end)) return;
    std::vector<double> z_true(static_cast<std::size_t>(d.ticks)), z_hat(static_cast<std::size_t>(d.ticks));
    bool truth_complete = true, estimates_complete = true;
    for (std::int64_t k = d.first; truth_complete && k < end; ++k) {
      truth_complete = true_position(k, d.task.die, &z_true[static_cast<std::size_t>(k - d.first)]);
      const auto e = z_hat_.find(k);
      estimates_complete = estimates_complete && e != z_hat_.end();
      z_hat[static_cast<std::size_t>(k - d.first)] = e != z_hat_.end() ? e->second : std::nan("");
    }
    if (!truth_complete) return;
    // Late estimates are waited for until a later one has come (they travel
    // in order on one connection: the missing ones will not come), or ten
    // iterations of truth after the die's end (the controller stopped
    // publishing), or the grace after the run: then the die is scored
    // without them.  (One iteration of truth was too short: under load the
    // estimates' connection lagged the truth's by more, and dies that had
    // every estimate on its way were scored NaN.)
    const bool later_estimate = !z_hat_.empty() && z_hat_.rbegin()->first >= end;
    const bool truth_far_ahead = !truth_.empty() && truth_.rbegin()->first >= end + 10 * d.ticks;
    const bool given_up = force || later_estimate || truth_far_ahead;
    if (!estimates_complete && !given_up) return;
    if (!estimates_complete) {
      ROS_WARN("evaluator: die %u scored without some of its estimates (they never arrived): MAE is NaN",
               d.task.die);
    }
    const poi_motion::DieMetrics m =
        poi_motion::compute_die_metrics(z_true, z_hat, z_end, d.task.target_m, sc_.h_encoder_s);
    auto s = boost::make_shared<poi_motion::TrialSummary>();
    s->header.stamp = ros::Time(static_cast<double>(end) * sc_.h_encoder_s);
    s->header.frame_id = "world";
    s->die = static_cast<std::int32_t>(d.task.die);
    s->offset_m = d.task.die <= sc_.offsets_m.size() ? sc_.offsets_m[d.task.die - 1] : std::nan("");
    s->sse_m = m.sse_m;
    s->mae_m = m.mae_m;
    s->st_s = m.st_s;
    const auto before = truth_.find(d.first - 1);
    const std::uint64_t fc0 = before != truth_.end() ? before->second->frames_captured : 0;
    s->frames = truth_.find(end - 1)->second->frames_captured - fc0;
    s->last = d.task.die >= d.task.dies;
    scored_.push_back(*s);
    summary_pub_.publish(s);
    const std::int64_t keep_from = d.first + d.ticks - 1;  // the next die may need the tick before its first
    pending_.erase(pending_.begin());
    z_hat_.erase(z_hat_.begin(), z_hat_.lower_bound(keep_from));
    truth_.erase(truth_.begin(), truth_.lower_bound(keep_from));
    if (s->last && !done_) {
      done_ = true;
      write_report();
      std_msgs::UInt64 n;
      n.data = scored_.size();
      done_pub_.publish(n);
    }
  }
}

void EvaluatorRos::write_report() const {
  std::ostringstream table;
  table << "die  offset_um |  SSE_um  seed_T1 |  MAE_um  seed_T1 |   ST_ms  seed_T1 | frames\n";
  const poi_motion::SeedTable& t1 = sc_.seed_table;
  char line[256];
  for (const poi_motion::TrialSummary& m : scored_) {
    const std::size_t d = static_cast<std::size_t>(m.die - 1);
    const bool ref = t1.present() && d < t1.sse_m.size();
    char a[16] = "", b[16] = "", c[16] = "", st[16];
    if (ref) {
      std::snprintf(a, sizeof a, "%.3f", t1.sse_m[d] * 1e6);
      std::snprintf(b, sizeof b, "%.3f", t1.mae_m[d] * 1e6);
      std::snprintf(c, sizeof c, "%.2f", t1.st_s[d] * 1e3);
    }
    if (std::isnan(m.st_s)) {
      std::snprintf(st, sizeof st, "never");
    } else {
      std::snprintf(st, sizeof st, "%.2f", m.st_s * 1e3);
    }
    std::snprintf(line, sizeof line, "%3d  %9.3f | %7.3f %8s | %7.3f %8s | %7s %8s | %6llu\n", m.die, m.offset_m * 1e6,
                  m.sse_m * 1e6, a, m.mae_m * 1e6, b, st, c, static_cast<unsigned long long>(m.frames));
    table << line;
  }
  ROS_INFO("evaluator: per-die table of the run:\n%s", table.str().c_str());
  if (report_.empty()) return;
  std::ofstream(report_ + "/table.txt") << table.str();
  std::ofstream csv(report_ + "/trial_summary.csv");
  csv << "die,offset_m,sse_m,mae_m,st_s,frames\n";
  for (const poi_motion::TrialSummary& m : scored_) {
    std::snprintf(line, sizeof line, "%d,%.12g,%.12g,%.12g,%.12g,%llu\n", m.die, m.offset_m, m.sse_m, m.mae_m, m.st_s,
                  static_cast<unsigned long long>(m.frames));
    csv << line;
  }
  if (!csv) ROS_ERROR("evaluator: could not write %s/trial_summary.csv", report_.c_str());
}

}  // namespace poi_motion_ros
