// How the sampler tells the publisher that records are waiting, without waking it every
// cycle. Waking a thread that sleeps on another CPU is the dearest thing a cycle did: on this
// project's VMs perf put the sampler's eventfd write at 28–33 % of the sampling thread's CPU
// (the wake-up's inter-processor interrupt). So the publisher sleeps on its own timer until the
// next record is due (PublisherPacer) and parks on the doorbell only when it finds none; the
// sampler rings only a parked publisher. Most cycles it costs the sampler one fence and one
// relaxed load, no system call.
//
// The race a doorbell must not lose: the publisher finds the queue empty, the sampler pushes
// and sees no one parked, the publisher parks, and sleeps past a waiting record. Both sides
// order their two steps with a full fence (push | fence | look for a parked consumer;
// announce parking | fence | look at the queue), so at least one of them sees the other.
#pragma once

#include <atomic>
#include <cstdint>

namespace imu::daemon {

class HandoffDoorbell {
 public:
  HandoffDoorbell();  // an eventfd; valid() says whether it could be made, error() why not
  ~HandoffDoorbell();
  HandoffDoorbell(const HandoffDoorbell&) = delete;
  HandoffDoorbell& operator=(const HandoffDoorbell&) = delete;

  bool valid() const { return fd_ >= 0; }
  int error() const { return error_; }  // errno of eventfd(2) when not valid

  // Producer, after a push. Real-time safe: rings (a non-blocking eventfd write) only when the
  // consumer is parked.
  void ring_if_parked() noexcept;
  // Producer, after a push, when every record is to wake the consumer at once.
  void ring() noexcept;

  // Consumer: parks until a ring, `timeout_ms` or — checked after announcing the wait, so a
  // push just before it is not slept through — `has_work()` being true already.
  template <class HasWork>
  void park(HasWork&& has_work, int timeout_ms) {
    parked_.store(true, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_seq_cst);
    if (!has_work()) wait(timeout_ms);
    parked_.store(false, std::memory_order_relaxed);
    drain();  // a ring that found work already taken must not end the next park at once
  }

  // Rings so far (the wake-ups the sampler paid for); any thread.
  std::uint64_t rings() const { return rings_.load(std::memory_order_relaxed); }

 private:
  void wait(int timeout_ms);
  void drain();

  int fd_ = -1;
  int error_ = 0;
  std::atomic<bool> parked_{false};
  std::atomic<std::uint64_t> rings_{0};
};

}  // namespace imu::daemon
