#include "poi_motion_ros/realtime_io.hpp"

#include <pthread.h>

#include <chrono>
#include <mutex>

#include <ros/poll_manager.h>

namespace poi_motion_ros {

RealtimeSpinner::RealtimeSpinner(ros::CallbackQueue* queue, int priority, const std::string& thread_name)
    : queue_(queue) {
  thread_ = std::thread([this, priority, thread_name] {
    grant_.set_on_this_thread(priority, thread_name);
    // callAvailable waits up to the timeout for a first callback, then runs
    // all that are queued: the quit flag is seen within 10 ms.
    while (!quit_.load(std::memory_order_acquire)) queue_->callAvailable(ros::WallDuration(0.01));
  });
}

RealtimeSpinner::~RealtimeSpinner() {
  quit_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void IoGrantSlot::set_on_this_thread(int priority, const std::string& thread_name) {
  pthread_setname_np(pthread_self(), thread_name.substr(0, 15).c_str());
  IoGrant g;
  g.fifo = poi_motion::set_current_thread_fifo(priority, &g.notes);
  grant_ = g;
  known_.store(true, std::memory_order_release);
}

IoGrant IoGrantSlot::wait() const {
  for (int i = 0; i < 200 && !known_.load(std::memory_order_acquire); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return known_.load(std::memory_order_acquire) ? grant_ : IoGrant{false, "thread not started"};
}

namespace {

std::mutex g_poll_mutex;
int g_poll_wanted = 0;  // the highest priority asked (guarded by g_poll_mutex)
int g_poll_applied = 0;
IoGrant g_poll_grant;

// Runs on roscpp's poll thread once per turn of its loop (before each poll):
// a lock and a compare when nothing changed.
void on_poll_turn() {
  std::lock_guard<std::mutex> lock(g_poll_mutex);
  if (g_poll_applied == g_poll_wanted) return;
  IoGrant g;
  g.fifo = poi_motion::set_current_thread_fifo(g_poll_wanted, &g.notes);
  g_poll_grant = g;
  g_poll_applied = g_poll_wanted;
}

}  // namespace

void raise_poll_thread_priority(int priority) {
  static std::once_flag registered;
  {
    std::lock_guard<std::mutex> lock(g_poll_mutex);
    if (priority <= g_poll_wanted) return;
    g_poll_wanted = priority;
  }
  std::call_once(registered, [] { ros::PollManager::instance()->addPollThreadListener(&on_poll_turn); });
}

IoGrant poll_thread_grant() {
  std::lock_guard<std::mutex> lock(g_poll_mutex);
  return g_poll_grant;
}

}  // namespace poi_motion_ros
