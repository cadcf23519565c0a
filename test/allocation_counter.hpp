// Counts every operator new while g_counting is set: the tests that hold
// code to "no allocation" (the control tick, the real-time path) replace the
// global allocation functions with these.  Include in exactly one source
// file of a test executable (it defines the replacements).
#pragma once

#include <atomic>
#include <cstdlib>
#include <new>
#include <sys/syscall.h>
#include <unistd.h>
#include <thread>

// These replacements pair malloc with free; GCC, inlining both into a test
// body, takes that for a new/delete mismatch.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

inline std::atomic<bool> g_counting{false};
inline std::atomic<long> g_allocations{0};
//! When set, only this thread's allocations count (a loop thread beside
//! others that may allocate, such as a vision thread).
inline std::atomic<std::thread::id> g_counted_thread{std::thread::id{}};

//! The same by the kernel's thread id (a thread that another library
//! started, found by its name in /proc/self/task); 0: not used.
inline std::atomic<long> g_counted_tid{0};

inline long this_tid() {
  thread_local const long tid = static_cast<long>(syscall(SYS_gettid));
  return tid;
}

inline bool counted_here() {
  if (!g_counting.load(std::memory_order_relaxed)) return false;
  const long tid = g_counted_tid.load(std::memory_order_relaxed);
  if (tid != 0) return this_tid() == tid;
  const std::thread::id only = g_counted_thread.load(std::memory_order_relaxed);
  return only == std::thread::id{} || only == std::this_thread::get_id();
}

void* operator new(std::size_t n) {
  if (counted_here()) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
