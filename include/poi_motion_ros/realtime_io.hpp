// The ROS side of a real-time loop's inputs and outputs, in wall-clock mode.
//
// A loop that holds its deadlines is no use when the samples it runs on reach
// it late.  In a process of roscpp a sample passes two threads before the
// loop's lock-free queue: roscpp's poll thread, which reads every socket of
// the process, and the thread that runs the subscriber's callback queue.
// Under CFS both share the CPUs with everything else of the machine (a bag
// recorder deserialising five 8 kHz topics, an evaluator, rosout), and on a
// loaded machine the samples came in bursts: measured in wall_clock_missed
// (nodes, recorded, 2 CPUs), 857 of 895 controller periods had no new
// encoder sample and the simulator took 3 199 of 3 200 ticks without their
// own command.  The same holds for the command on its way back.
//
// So the threads of that path run SCHED_FIFO, below the loops they serve:
// the callback thread (RealtimeSpinner) and the command's publisher thread
// (RealtimeOutbox); what they do per message is short (a push into a queue,
// a serialisation), so they leave the CPUs to the rest of the machine.
// roscpp's poll thread (raise_poll_thread_priority) is on the path too, but
// it also writes every message of the process to other processes: with 8 kHz
// telemetry in node mode that is a CPU's worth, so raising it is an option
// (~rt_poll_thread), not the default.
#pragma once

#include <semaphore.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include <ros/callback_queue.h>

#include "poi_motion/rt/realtime_loop.hpp"
#include "poi_motion/rt/spsc_queue.hpp"

namespace poi_motion_ros {

//! What a thread of the path was granted.
struct IoGrant {
  bool fifo = false;  //!< SCHED_FIFO at the asked priority
  std::string notes;  //!< why not (empty when granted, or when not asked: priority 0)
};

//! What an io thread got, set once by the thread itself, read by anyone.
class IoGrantSlot {
 public:
  //! On the io thread, first: names it (15 characters at most) and asks for
  //! SCHED_FIFO `priority` (0: normal scheduling).
  void set_on_this_thread(int priority, const std::string& thread_name);
  //! Waits (up to 1 s) for the thread to have set its scheduling, then says what it got.
  IoGrant wait() const;

 private:
  std::atomic<bool> known_{false};
  IoGrant grant_;
};

//! A thread of its own that runs one callback queue, at SCHED_FIFO
//! `priority` when the process may (0: normal scheduling), in place of a
//! ros::AsyncSpinner.  Stops and joins in the destructor.
class RealtimeSpinner {
 public:
  RealtimeSpinner(ros::CallbackQueue* queue, int priority, const std::string& thread_name);
  ~RealtimeSpinner();
  RealtimeSpinner(const RealtimeSpinner&) = delete;
  RealtimeSpinner& operator=(const RealtimeSpinner&) = delete;
  //! Waits (up to 1 s) for the thread to have set its scheduling, then says what it got.
  IoGrant grant() const { return grant_.wait(); }

 private:
  ros::CallbackQueue* queue_;
  std::atomic<bool> quit_{false};
  IoGrantSlot grant_;
  std::thread thread_;
};

//! roscpp reads the sockets of every subscription and service of the process
//! on one poll thread of its own.  This puts it under SCHED_FIFO `priority`
//! (from inside it, at its next turn: within its 100 ms poll timeout).
//! Several callers in one process (nodelets in one manager): the highest
//! priority asked wins.  0 or a refusal: it keeps normal scheduling, and
//! poll_thread_grant() says why.
void raise_poll_thread_priority(int priority);
//! What the poll thread got so far (fifo false until it has taken its turn).
IoGrant poll_thread_grant();

//! A real-time loop's outbox: the loop pushes plain values (never blocks,
//! never allocates; full: dropped and counted), a thread of its own at
//! SCHED_FIFO `priority` hands each to `publish` (which may allocate and call
//! ROS) in order.  The pattern of realtime_tools' RealtimePublisher.
template <class T>
class RealtimeOutbox {
 public:
  RealtimeOutbox(std::size_t capacity, int priority, const std::string& thread_name,
                 std::function<void(const T&)> publish)
      : q_(capacity), publish_(std::move(publish)) {
    sem_init(&wake_, 0, 0);
    thread_ = std::thread([this, priority, thread_name] {
      grant_.set_on_this_thread(priority, thread_name);
      T v;
      while (true) {
        while (sem_wait(&wake_) != 0 && errno == EINTR) {
        }
        while (q_.pop(v)) publish_(v);
        if (quit_.load(std::memory_order_acquire)) return;
      }
    });
  }
  ~RealtimeOutbox() {
    quit_.store(true, std::memory_order_release);
    sem_post(&wake_);
    if (thread_.joinable()) thread_.join();
    sem_destroy(&wake_);
  }
  RealtimeOutbox(const RealtimeOutbox&) = delete;
  RealtimeOutbox& operator=(const RealtimeOutbox&) = delete;
  //! The loop's side: real-time safe.  False when full (counted in dropped()).
  bool push(const T& v) noexcept {
    const bool ok = q_.push(v);
    sem_post(&wake_);
    return ok;
  }
  std::uint64_t dropped() const { return q_.dropped(); }
  //! Waits (up to 1 s) for the thread to have set its scheduling.
  IoGrant grant() const { return grant_.wait(); }

 private:
  poi_motion::SpscQueue<T> q_;
  std::function<void(const T&)> publish_;
  sem_t wake_;
  std::atomic<bool> quit_{false};
  IoGrantSlot grant_;
  std::thread thread_;
};

//! The io threads' priority from a loop's: five steps below it (the loop
//! preempts them), 0 when the loop has none.  `~io_rt_priority` overrides.
inline int default_io_priority(int loop_priority) { return loop_priority > 5 ? loop_priority - 5 : 0; }

}  // namespace poi_motion_ros
