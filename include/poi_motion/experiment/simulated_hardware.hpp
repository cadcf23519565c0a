// The simulated machine behind the hardware interface (rt/hardware_interface.hpp):
// what a real encoder, amplifier and camera would give the control loop,
// from SimulatedMachine.
//
// On the full machine a captured frame is rendered and located (DieLocalizer)
// on a vision thread of its own: the loop hands it the scene and the frame's
// seed through a lock-free queue (SimulatedMachine::capture_scene; a full
// queue drops the frame and counts it), and the result comes back through
// another with its capture stamp.  It reaches the controller at the
// camera's release tick (capture + tau_v, as in run_closed_loop) or, if the
// vision thread was slower than that, when it arrives: counted as late.
// With wait_for_vision the loop waits for each frame by its release tick,
// and a run is bit for bit run_closed_loop's (same seed): the rendering
// takes the same draws, only on another thread.
//
// read() and write() are real-time safe: no allocation, no lock (the vision
// thread is woken through a POSIX semaphore), no log call; wait_for_vision
// spins and is for tests and lock-step runs, not for a real-time loop.
#pragma once

#include <semaphore.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>

#include <opencv2/core.hpp>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/rt/hardware_interface.hpp"
#include "poi_motion/rt/spsc_queue.hpp"
#include "poi_motion/sim/lockstep.hpp"
#include "poi_motion/vision/die_localizer.hpp"

namespace poi_motion {

struct SimulatedHardwareOptions {
  //! Full machine: render and locate each frame on a vision thread (else on
  //! the loop thread, as run_closed_loop does).
  bool vision_thread = true;
  //! read(k) waits for every frame due by k: deterministic, not real-time.
  bool wait_for_vision = false;
  //! SCHED_FIFO priority of the vision thread (below the loop's), 0: normal
  //! scheduling.  A real machine's image processing has a core or a
  //! priority of its own; at normal priority a busy machine stalls it for
  //! milliseconds, and frames later than the estimator's history are lost.
  int vision_priority = 0;
};

class SimulatedHardware final : public HardwareInterface {
 public:
  //! Not real-time safe: builds the machine and starts the vision thread.
  //! `initial_roi_m`: where the camera looks at the first capture (the
  //! controller's roi_request_m() before its first tick).  Throws ConfigError.
  SimulatedHardware(const Scenario& sc, std::uint64_t seed, double initial_roi_m,
                    const SimulatedHardwareOptions& options = {});
  //! Stops and joins the vision thread.
  ~SimulatedHardware() override;
  SimulatedHardware(const SimulatedHardware&) = delete;
  SimulatedHardware& operator=(const SimulatedHardware&) = delete;

  void read(std::uint64_t k, SensorReadings& out) noexcept override;
  void write(const ActuatorCommand& cmd) noexcept override;

  //! The machine (truth, counters).  The loop thread's: read it from there
  //! or after the loop.
  const SimulatedMachine& machine() const { return machine_; }

  //! Truth: the world x of the die being placed when the last read() sampled
  //! the sensors (before the command moved the table) [m].
  double die_position_at_read_m() const { return z_true_read_m_; }

  //! Frames the camera captured (on the grid and not dropped by the camera).
  std::uint64_t frames_captured() const { return captured_; }
  //! Frames handed to the controller.
  std::uint64_t frames_delivered() const { return delivered_; }
  //! Results that came back after their release tick (delivered when they came).
  std::uint64_t frames_late() const { return late_; }
  //! Frames lost on the way: a queue to or from the vision thread was full,
  //! the vision thread was 64 frames behind, or more than
  //! SensorReadings::kMaxFrames were due in one period.
  std::uint64_t frames_dropped() const;
  //! Not real-time safe; once the loop no longer calls read() or write():
  //! waits (at most `timeout_s`) for the vision thread to finish the frames
  //! it was given and returns the located ones that had not reached the
  //! controller (still in flight when the run ended).  Then
  //! frames_captured() = frames_delivered() + frames_dropped() + the frames
  //! not located (vision_status() other than kFound) + this.
  std::uint64_t finish(double timeout_s = 5.0);
  //! Localiser results by DieStatus (kFound ... kBadImage), full machine.
  std::array<std::uint64_t, 5> vision_status() const;
  //! Longest render + locate of one frame on the vision thread [s].
  double vision_max_s() const { return vision_max_s_.load(std::memory_order_relaxed); }
  //! The vision thread runs SCHED_FIFO at options.vision_priority (false: refused or not asked).
  bool vision_fifo() const { return vision_fifo_.load(std::memory_order_acquire); }

 private:
  struct Job {
    std::int64_t release_tick;
    double capture_s;
    double roi_center_m;
    CameraRenderer::FrameSeed seed;
    int n;
    std::array<SceneDie, 7> scene;  //!< the die under the camera and up to three on either side
  };
  struct Result {
    std::int64_t release_tick;
    double capture_s;
    double position_m;  //!< NaN: no die located
  };
  void vision_main();
  void locate_inline(const Capture& c, double t);
  void count_status(int status) noexcept;

  Scenario sc_;
  SimulatedHardwareOptions opt_;
  SimulatedMachine machine_;
  bool full_;
  double roi_m_;
  double z_true_read_m_ = 0.0;
  cv::Mat frame_;                         //!< inline rendering (vision_thread = false)
  std::unique_ptr<DieLocalizer> localizer_;  //!< inline locating
  ReleaseQueue<Result> pending_{256};     //!< results waiting for their release tick
  SpscQueue<Job> jobs_{64};
  SpscQueue<Result> results_{64};
  std::array<std::int64_t, 64> outstanding_{};  //!< release ticks of the jobs sent, in order
  std::size_t out_head_ = 0, out_tail_ = 0;
  std::uint64_t captured_ = 0, delivered_ = 0, late_ = 0, overflow_ = 0, busy_ = 0;
  std::array<std::atomic<std::uint64_t>, 5> status_{};
  std::atomic<double> vision_max_s_{0.0};
  std::atomic<bool> quit_{false};
  std::atomic<bool> vision_fifo_{false};
  std::atomic<bool> vision_busy_{false};   //!< a job is being rendered and located
  sem_t wake_;
  std::thread vision_;
};

}  // namespace poi_motion
