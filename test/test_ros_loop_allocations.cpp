// The ROS controller's real-time loop (wall-clock mode, issue 13) allocates
// nothing and takes no lock: the controller runs in this process, fed by a
// fake machine (a mass on the encoder topic at 8 kHz, a camera reporting the
// die nearest the ROI the commands ask for), and every operator new and
// every pthread mutex, rwlock, condition and semaphore wait on the loop
// thread (named poi_ctl_loop, found in /proc/self/task) is counted while
// the job runs through die changes (learning), frames and telemetry.
// Needs a ROS master: test/ros_loop_allocations.test.
#include <dirent.h>
#include <dlfcn.h>
#include <pthread.h>
#include <semaphore.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <diagnostic_msgs/DiagnosticArray.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "poi_motion/EncoderSample.h"
#include "poi_motion/ForceCommand.h"
#include "poi_motion/VisionMeasurement.h"
#include "poi_motion_ros/controller_ros.hpp"

#include "allocation_counter.hpp"

namespace {

std::atomic<long> g_lock_calls{0};

bool lock_counted_here() { return g_counted_tid.load(std::memory_order_relaxed) != 0 && counted_here(); }

template <typename F>
F real(const char* name) {
  return reinterpret_cast<F>(dlsym(RTLD_NEXT, name));
}

}  // namespace

// Interposed (the executable exports them, so the shared libraries' calls
// come here too): count on the loop thread, then do what libc does.
extern "C" {
int pthread_mutex_lock(pthread_mutex_t* m) {
  static const auto f = real<int (*)(pthread_mutex_t*)>("pthread_mutex_lock");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(m);
}
int pthread_mutex_trylock(pthread_mutex_t* m) {
  static const auto f = real<int (*)(pthread_mutex_t*)>("pthread_mutex_trylock");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(m);
}
int pthread_rwlock_rdlock(pthread_rwlock_t* l) {
  static const auto f = real<int (*)(pthread_rwlock_t*)>("pthread_rwlock_rdlock");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(l);
}
int pthread_rwlock_wrlock(pthread_rwlock_t* l) {
  static const auto f = real<int (*)(pthread_rwlock_t*)>("pthread_rwlock_wrlock");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(l);
}
int pthread_cond_wait(pthread_cond_t* c, pthread_mutex_t* m) {
  static const auto f = real<int (*)(pthread_cond_t*, pthread_mutex_t*)>("pthread_cond_wait");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(c, m);
}
int sem_wait(sem_t* s) {
  static const auto f = real<int (*)(sem_t*)>("sem_wait");
  if (lock_counted_here()) g_lock_calls.fetch_add(1, std::memory_order_relaxed);
  return f(s);
}
}

namespace {

//! The kernel id of this process's thread named `name` (0: none).
long thread_named(const std::string& name) {
  DIR* d = opendir("/proc/self/task");
  if (!d) return 0;
  long found = 0;
  while (dirent* e = readdir(d)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream f(std::string("/proc/self/task/") + e->d_name + "/comm");
    std::string comm;
    std::getline(f, comm);
    if (comm == name) found = std::atol(e->d_name);
  }
  closedir(d);
  return found;
}

//! A machine as a user's driver would be, in this process: a 4 kg mass on
//! 40 N s/m driven by the latest command, its encoder at 8 kHz on wall-clock
//! deadlines, and a camera every 8 samples reporting (with the capture
//! sample's stamp) the die nearest the ROI the controller asked for.
class FakeMachine {
 public:
  explicit FakeMachine(ros::NodeHandle nh) {
    nh.setCallbackQueue(&queue_);
    encoder_pub_ = nh.advertise<poi_motion::EncoderSample>("encoder", 1000);
    vision_pub_ = nh.advertise<poi_motion::VisionMeasurement>("vision/measurement", 1000);
    command_sub_ = nh.subscribe("command", 1000, &FakeMachine::on_command, this, ros::TransportHints().tcpNoDelay());
    spinner_ = std::make_unique<ros::AsyncSpinner>(1, &queue_);
    spinner_->start();
  }
  ~FakeMachine() { stop(); }

  void start() { thread_ = std::thread([this] { run(); }); }
  void stop() {
    quit_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::uint64_t samples() const { return k_.load(); }
  std::uint32_t encoder_subscribers() const { return encoder_pub_.getNumSubscribers(); }
  std::uint64_t commands() const { return commands_.load(); }

 private:
  void on_command(const poi_motion::ForceCommand::ConstPtr& c) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (std::isfinite(c->force_n)) force_n_ = c->force_n;
    if (std::isfinite(c->camera_roi_m)) roi_m_ = c->camera_roi_m;
    ++commands_;
  }

  void run() {
    const double h = 125e-6, m = 4.0, c = 40.0, pitch = 220e-6;
    double x = 0.0, v = 0.0;
    auto next = std::chrono::steady_clock::now();
    ros::Time capture_stamp;
    double capture_die_m = 0.0;
    for (std::uint64_t k = 0; !quit_ && ros::ok(); ++k) {
      next += std::chrono::microseconds(125);
      std::this_thread::sleep_until(next);
      double f = 0.0, roi = 0.0;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        f = force_n_;
        roi = roi_m_;
      }
      auto e = boost::make_shared<poi_motion::EncoderSample>();
      e->header.stamp = ros::Time::now();
      e->header.frame_id = "world";
      e->tick = k;
      e->position_m = x;
      encoder_pub_.publish(e);
      if (k % 8 == 0) {
        // The die under the camera: the one nearest the ROI (die j at x - j pitch).
        const double j = std::max(0.0, std::round((x - roi) / pitch));
        capture_stamp = e->header.stamp;
        capture_die_m = x - j * pitch;
      } else if (k % 8 == 7) {  // released 7 samples after the capture
        auto vm = boost::make_shared<poi_motion::VisionMeasurement>();
        vm->header.stamp = capture_stamp;
        vm->header.frame_id = "camera";
        vm->x_m = capture_die_m;
        vm->sigma_m = 3.5e-6;
        vm->status = poi_motion::VisionMeasurement::STATUS_FOUND;
        vm->confidence = 1.0;
        vision_pub_.publish(vm);
      }
      // Exact ZOH is not needed here: semi-implicit Euler at 8 kHz.
      v += h * (f - c * v) / m;
      x += h * v;
      k_ = k + 1;
    }
  }

  ros::CallbackQueue queue_;
  std::unique_ptr<ros::AsyncSpinner> spinner_;
  ros::Publisher encoder_pub_, vision_pub_;
  ros::Subscriber command_sub_;
  std::mutex mutex_;
  double force_n_ = 0.0, roi_m_ = 0.0;
  std::atomic<bool> quit_{false};
  std::atomic<std::uint64_t> k_{0}, commands_{0};
  std::thread thread_;
};

std::string diag_value(const diagnostic_msgs::DiagnosticStatus& st, const std::string& key) {
  for (const auto& kv : st.values) {
    if (kv.key == key) return kv.value;
  }
  return "";
}

}  // namespace

// GIVEN the controller in wall-clock mode on its real-time loop, fed by a
// machine at 8 kHz with a camera WHEN its job runs for 2 s (about 40 die
// changes with their learning, 2000 frames, every tick's telemetry) THEN the
// loop thread allocated nothing and took no lock, and the loop ran: ticks,
// commands and fused frames moved.
TEST(RosLoop, TheWallClockLoopAllocatesNothingAndTakesNoLock) {
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~controller");
  pnh.setParam("scenario_file", std::string(POI_MOTION_SOURCE_DIR) + "/test/config/attack_fields_dies.yaml");
  pnh.setParam("wall_clock", true);
  pnh.setParam("rt_priority", 0);  // the test needs no real-time scheduling
  pnh.setParam("rt_lock_memory", false);
  pnh.setParam("diagnostics_period_s", 0.1);
  // The fake machine is a thread at normal priority: a gap of its samples on
  // a busy machine must not fault the job (its figures are not the point here).
  pnh.setParam("max_encoder_gap_ticks", 4000);
  pnh.setParam("encoder_gate_um", 1000.0);  // as experiment.launch gives the wall-clock mode
  std::mutex diag_mutex;
  diagnostic_msgs::DiagnosticStatus last;
  ros::Subscriber diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 100, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& a) {
        for (const auto& st : a->status) {
          if (st.name == "poi_motion controller") {
            std::lock_guard<std::mutex> lock(diag_mutex);
            last = st;
          }
        }
      });
  ros::AsyncSpinner spinner(1);
  spinner.start();
  auto controller = std::make_unique<poi_motion_ros::ControllerRos>(nh, pnh);
  FakeMachine machine(ros::NodeHandle{});
  // The controller connects to the encoder topic before the first sample.
  for (int i = 0; i < 500 && machine.encoder_subscribers() == 0; ++i) ros::WallDuration(0.01).sleep();
  ASSERT_GT(machine.encoder_subscribers(), 0u) << "the controller never subscribed to encoder";
  machine.start();
  // Warm up: the loop has started on the machine's samples and the job runs.
  for (int i = 0; i < 1000 && controller->ticks() < 4000; ++i) ros::WallDuration(0.005).sleep();
  ASSERT_GE(controller->ticks(), 4000u) << "the loop never ran on the machine's samples";
  const long tid = thread_named("poi_ctl_loop");
  ASSERT_NE(tid, 0) << "no thread named poi_ctl_loop";
  const std::uint64_t ticks0 = controller->ticks(), commands0 = machine.commands();
  std::string fused0;
  {
    std::lock_guard<std::mutex> lock(diag_mutex);
    fused0 = diag_value(last, "frames fused");
  }
  g_allocations = 0;
  g_lock_calls = 0;
  g_counted_tid = tid;
  g_counting = true;
  ros::WallDuration(2.0).sleep();
  g_counting = false;
  g_counted_tid = 0;
  const std::uint64_t ticks = controller->ticks() - ticks0, commands = machine.commands() - commands0;
  ros::WallDuration(0.3).sleep();  // a later /diagnostics
  std::string fused1, state, why;
  {
    std::lock_guard<std::mutex> lock(diag_mutex);
    fused1 = diag_value(last, "frames fused");
    state = diag_value(last, "supervisor state");
    for (const auto& kv : last.values) why += kv.key + "=" + kv.value + "; ";
  }
  machine.stop();
  std::fprintf(stderr, "[ measured ] 2 s on the loop thread: %llu ticks, %llu commands, frames fused %s -> %s, "
              "supervisor %s; %ld allocations, %ld lock calls\n",
              static_cast<unsigned long long>(ticks), static_cast<unsigned long long>(commands), fused0.c_str(),
              fused1.c_str(), state.c_str(), g_allocations.load(), g_lock_calls.load());
  EXPECT_EQ(g_allocations.load(), 0) << "operator new on the loop thread";
  EXPECT_EQ(g_lock_calls.load(), 0) << "a mutex, rwlock, condition or semaphore wait on the loop thread";
  EXPECT_GT(ticks, 8000u) << "the loop did not run at about 8 kHz";
  EXPECT_GT(commands, 4000u) << "the commands did not reach the machine";
  ASSERT_FALSE(fused0.empty());
  ASSERT_FALSE(fused1.empty());
  EXPECT_GT(std::stoull(fused1), std::stoull(fused0) + 100) << "the camera's frames were not fused: " << why;
  controller.reset();
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_ros_loop_allocations");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
