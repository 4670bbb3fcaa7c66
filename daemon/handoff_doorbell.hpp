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
  // An eventfd; valid() says whether it could be made, error() why not. `paced`: the consumer
  // keeps its own time (await's due_s) and pushed() rings only a parked consumer; otherwise
  // every push rings and the consumer parks at once (sampler.publisher_wake: every_cycle).
  explicit HandoffDoorbell(bool paced = true);
  ~HandoffDoorbell();
  HandoffDoorbell(const HandoffDoorbell&) = delete;
  HandoffDoorbell& operator=(const HandoffDoorbell&) = delete;

  bool valid() const { return fd_ >= 0; }
  int error() const { return error_; }  // errno of eventfd(2) when not valid

  // Producer, after each push: ring_if_parked() when paced, ring() otherwise. Real-time safe.
  void pushed() noexcept {
    if (paced_) {
      ring_if_parked();
    } else {
      ring();
    }
  }
  // Rings (a non-blocking eventfd write) only when the consumer is parked.
  void ring_if_parked() noexcept;
  // Rings whatever the consumer does (also to end a park early, e.g. when stopping).
  void ring() noexcept;

  // Consumer, before taking work: when paced and `due_s` > 0 (monotonic seconds, when the next
  // work should be there: PublisherPacer), sleeps until then (at most `timeout_ms`) unless
  // there is work already; then, if there is still none, parks (below).
  template <class HasWork>
  void await(HasWork&& has_work, double due_s, int timeout_ms) {
    if (paced_ && due_s > 0.0 && !has_work()) sleep_until_due(due_s, timeout_ms);
    if (!has_work()) park(has_work, timeout_ms);
  }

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
  static void sleep_until_due(double due_s, int timeout_ms);

  bool paced_;
  int fd_ = -1;
  int error_ = 0;
  std::atomic<bool> parked_{false};
  std::atomic<std::uint64_t> rings_{0};
};

}  // namespace imu::daemon
