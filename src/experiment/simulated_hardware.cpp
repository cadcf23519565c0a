#include "poi_motion/experiment/simulated_hardware.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <ctime>
#include <limits>
#include <vector>

namespace poi_motion {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

SimulatedHardware::SimulatedHardware(const Scenario& sc, std::uint64_t seed, double initial_roi_m,
                                     const SimulatedHardwareOptions& options)
    : sc_(sc), opt_(options), machine_(sc, seed), full_(sc.machine == Machine::kFull), roi_m_(initial_roi_m) {
  sem_init(&wake_, 0, 0);
  if (!full_) return;
  if (!opt_.vision_thread) {
    localizer_ = std::make_unique<DieLocalizer>(sc_.localizer);
    return;
  }
  vision_ = std::thread([this] { vision_main(); });
}

SimulatedHardware::~SimulatedHardware() {
  quit_.store(true, std::memory_order_release);
  sem_post(&wake_);
  if (vision_.joinable()) vision_.join();
  sem_destroy(&wake_);
}

void SimulatedHardware::count_status(int status) noexcept {
  if (status >= 0 && status < static_cast<int>(status_.size())) {
    status_[static_cast<std::size_t>(status)].fetch_add(1, std::memory_order_relaxed);
  }
}

// The vision thread: not real time.  Its own renderer and localiser; the
// frame's noise comes with the job, so it renders the frame the machine
// would have rendered at the capture.
void SimulatedHardware::vision_main() {
  pthread_setname_np(pthread_self(), "poi_vision");
  if (opt_.vision_priority > 0) {
    sched_param sp{};
    sp.sched_priority = opt_.vision_priority;
    vision_fifo_.store(pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0, std::memory_order_release);
  }
  CameraRenderer camera(sc_.camera);
  DieLocalizer localizer(sc_.localizer);
  std::vector<SceneDie> scene;
  scene.reserve(7);
  cv::Mat frame;
  Job j{};
  while (true) {
    while (sem_wait(&wake_) != 0 && errno == EINTR) {
    }
    if (quit_.load(std::memory_order_acquire)) return;
    while (true) {
      vision_busy_.store(true, std::memory_order_seq_cst);
      if (!jobs_.pop(j)) {
        vision_busy_.store(false, std::memory_order_seq_cst);
        break;
      }
      const auto t0 = std::chrono::steady_clock::now();
      scene.assign(j.scene.begin(), j.scene.begin() + j.n);
      camera.render(scene, j.seed, frame);
      const DieMeasurement dm = localizer.locate(frame);
      count_status(static_cast<int>(dm.status));
      const double x = dm.status == DieStatus::kFound ? j.roi_center_m + dm.x_m : kNaN;
      results_.push({j.release_tick, j.capture_s, x});  // full: counted in results_.dropped()
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (s > vision_max_s_.load(std::memory_order_relaxed)) vision_max_s_.store(s, std::memory_order_relaxed);
    }
  }
}

void SimulatedHardware::locate_inline(const Capture& c, double t) {
  const DieMeasurement dm = localizer_->locate(frame_);
  count_status(static_cast<int>(dm.status));
  if (dm.status == DieStatus::kFound) {
    pending_.push(c.release_tick, {c.release_tick, t, c.roi_center_m + dm.x_m});  // full: counted
  }
}

void SimulatedHardware::read(std::uint64_t k, SensorReadings& out) noexcept {
  const std::int64_t kk = static_cast<std::int64_t>(k);
  machine_.begin_tick(kk);
  const double t = machine_.time_s();
  z_true_read_m_ = machine_.die_position_m(machine_.die(), t);
  out.tick = k;
  out.frames = 0;
  out.frames_overflow = 0;
  if (full_ && !opt_.vision_thread) {
    const Capture c = machine_.capture(roi_m_, frame_);  // rendered here, as run_closed_loop does
    if (c.captured) {
      ++captured_;
      locate_inline(c, t);
    }
  } else {
    const Capture c = machine_.capture_scene(roi_m_);
    if (c.captured) {
      ++captured_;
      if (!full_) {
        pending_.push(c.release_tick, {c.release_tick, t, c.synthetic_m});  // full: counted
      } else {
        Job j;
        j.release_tick = c.release_tick;
        j.capture_s = t;
        j.roi_center_m = c.roi_center_m;
        j.seed = c.frame_seed;
        const std::vector<SceneDie>& scene = machine_.scene();
        j.n = static_cast<int>(std::min(scene.size(), j.scene.size()));
        std::copy(scene.begin(), scene.begin() + j.n, j.scene.begin());
        if (out_head_ - out_tail_ >= outstanding_.size()) {
          ++busy_;  // the vision thread is that many frames behind
        } else if (jobs_.push(j)) {  // full: counted in jobs_.dropped()
          outstanding_[out_head_++ % outstanding_.size()] = j.release_tick;
          sem_post(&wake_);
        }
      }
    }
  }
  // What the vision thread has done: each result in the order sent.
  Result r{};
  while (out_tail_ != out_head_) {
    const bool due = outstanding_[out_tail_ % outstanding_.size()] <= kk;
    if (!results_.pop(r)) {
      if (!(opt_.wait_for_vision && due)) break;
      std::this_thread::yield();  // wait_for_vision only: not real-time
      continue;
    }
    ++out_tail_;
    if (r.release_tick < kk) ++late_;
    if (std::isfinite(r.position_m)) pending_.push(r.release_tick, r);  // full: counted
  }
  pending_.release(kk, [&](const Result& p) {
    if (out.frames < SensorReadings::kMaxFrames) {
      out.frame[static_cast<std::size_t>(out.frames++)] = {p.capture_s, p.position_m};
      ++delivered_;
    } else {
      ++out.frames_overflow;
      ++overflow_;
    }
  });
  out.encoder_m = machine_.encoder();
}

void SimulatedHardware::write(const ActuatorCommand& cmd) noexcept {
  machine_.apply_force(cmd.force_n);
  roi_m_ = cmd.camera_roi_m;
}

std::uint64_t SimulatedHardware::finish(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while ((jobs_.size() > 0 || vision_busy_.load(std::memory_order_seq_cst)) &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  std::uint64_t in_flight = pending_.size();
  Result r{};
  while (results_.pop(r)) {
    ++out_tail_;
    if (std::isfinite(r.position_m)) ++in_flight;
  }
  pending_.clear();
  return in_flight;
}

std::uint64_t SimulatedHardware::frames_dropped() const {
  return jobs_.dropped() + results_.dropped() + busy_ + overflow_ + pending_.dropped();
}

std::array<std::uint64_t, 5> SimulatedHardware::vision_status() const {
  std::array<std::uint64_t, 5> s{};
  for (std::size_t i = 0; i < s.size(); ++i) s[i] = status_[i].load(std::memory_order_relaxed);
  return s;
}

}  // namespace poi_motion
