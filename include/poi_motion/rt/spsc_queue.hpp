// A bounded, lock-free, single-producer single-consumer queue: the path
// between the real-time loop and everything else (sensor callbacks into the
// loop, telemetry out of it).  push() and pop() are wait-free, never
// allocate and never block; a push into a full queue is refused and counted
// (what does not fit is dropped, never waited for).
//
// Capacity is fixed at construction (rounded up to a power of two); the
// storage is allocated then, not later.  One thread may push, one may pop.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>
#include <vector>

namespace poi_motion {

template <class T>
class SpscQueue {
  static_assert(std::is_nothrow_copy_assignable_v<T>, "SpscQueue holds plain values");

 public:
  //! Not real-time safe (allocates).  capacity >= 1.
  explicit SpscQueue(std::size_t capacity) : slots_(round_up(capacity)), mask_(slots_.size() - 1) {}

  SpscQueue(const SpscQueue&) = delete;
  SpscQueue& operator=(const SpscQueue&) = delete;

  //! Producer.  Real-time safe.  False (and counted) when full.
  bool push(const T& v) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_cache_ >= slots_.size()) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head - tail_cache_ >= slots_.size()) {
        dropped_.fetch_add(1, std::memory_order_relaxed);
        return false;
      }
    }
    slots_[head & mask_] = v;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  //! Consumer.  Real-time safe.  False when empty.
  bool pop(T& out) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_cache_) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail == head_cache_) return false;
    }
    out = slots_[tail & mask_];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  std::size_t capacity() const noexcept { return slots_.size(); }
  //! Pushes refused because the queue was full (any thread may read it).
  std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  //! Elements in the queue now (exact only when neither side is moving).
  std::size_t size() const noexcept {
    return head_.load(std::memory_order_acquire) - tail_.load(std::memory_order_acquire);
  }

 private:
  static std::size_t round_up(std::size_t n) {
    std::size_t c = 1;
    while (c < n) c <<= 1;
    return c;
  }
  static constexpr std::size_t kLine = 64;  // keep the two sides on separate cache lines

  std::vector<T> slots_;
  const std::size_t mask_;
  alignas(kLine) std::atomic<std::size_t> head_{0};  // written by the producer
  std::size_t tail_cache_ = 0;                        // the producer's view of tail_
  alignas(kLine) std::atomic<std::size_t> tail_{0};  // written by the consumer
  std::size_t head_cache_ = 0;                        // the consumer's view of head_
  alignas(kLine) std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace poi_motion
