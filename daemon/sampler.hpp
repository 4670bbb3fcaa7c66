// The real-time sampling thread: wakes on absolute deadlines of CLOCK_MONOTONIC (or on the
// data-ready line), reads the array, runs the estimator, and hands a CycleRecord to the
// publisher through a lock-free queue. In the loop: no allocation, no logging, no lock; the
// only ways in are lock-free mailboxes (commands) and the only way out is the record queue.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <thread>

#include "daemon/accounting_bus.hpp"
#include "daemon/cycle_record.hpp"
#include "daemon/handoff_doorbell.hpp"
#include "daemon/realtime.hpp"
#include "daemon/spsc_queue.hpp"
#include "fusion/board_estimator.hpp"
#include "fusion/sensor_calibration.hpp"
#include "hal/clock.hpp"
#include "hal/gpio_line.hpp"
#include "hal/imu_array_reader.hpp"

namespace imu::daemon {

struct SamplerOptions {
  double rate_hz = 100.0;
  RealtimeRequest realtime;
  int error_limit = 3;  // consecutive failed cycles before a sensor is failed
  // Consecutive reads returning the very same 14 bytes before a sensor is failed as frozen
  // (at a 1 kHz output rate, noise makes two equal bursts practically impossible): 4 cycles
  // mark it within 50 ms at 100 Hz. Only a chip whose bursts changed in most reads before the
  // run: one quieter than one LSB repeats for real. A frozen sensor is re-initialised, not resumed.
  int frozen_read_limit = 4;
  double retry_period_s = 1.0;  // first retry of a failed sensor; doubles up to retry_max_s
  double retry_max_s = 30.0;
  // A sensor that fails again within this time of coming back keeps its longer retry
  // interval (a flapping connector backs off); ok this long, it starts from retry_period_s.
  double retry_stable_s = 10.0;
  // Data-ready pacing (docs/design/data-ready.md): wake on this line's edges (the INT pin of
  // sensor data_ready_sensor, the reference) instead of the timer, one cycle per reference
  // period: an edge less than half a period after the last one taken is not a new period.
  hal::GpioEdgeInput* data_ready = nullptr;
  int data_ready_sensor = 0;
  // Ring the publisher's doorbell after every record (sampler.publisher_wake: every_cycle)
  // instead of only when it is parked waiting for one (paced): HandoffDoorbell's mode.
  bool ring_every_cycle = false;
};

// A sensor's chip as its driver last found it (identity and magnetometer), for status.
struct SensorChipReport {
  bool initialised = false;
  hal::ChipKind chip = hal::ChipKind::unknown;
  std::uint8_t who_am_i = 0;  // as last read; 0 when the chip never answered
  hal::MagnetometerState magnetometer = hal::MagnetometerState::off;
  std::uint8_t magnetometer_wia = 0;  // as read (0 when nothing answered at 0x0C)
};

// Fault handling events since start, for health and status. Written by the sampling thread
// only (relaxed atomics: any thread may read them at any time, none ever blocks).
struct SamplerEvents {
  std::uint64_t sensor_failures = 0;     // a sensor marked failed (errors, NACKs, frozen)
  std::uint64_t sensor_retries = 0;      // attempts to bring a failed sensor back
  std::uint64_t sensor_recoveries = 0;   // attempts that succeeded
  std::uint64_t sensor_resumes = 0;      // of which without re-initialisation
  std::uint64_t mux_hangs = 0;           // runs of error_limit cycles with no mux channel selectable
  std::uint64_t mux_resets = 0;          // RESET pulses that went out
  std::uint64_t mux_reset_failures = 0;  // RESET impossible (no line, GPIO error)
  // The reader's stuck-bus recovery: its counters and where it stands now.
  hal::BusRecoveryCounters bus_recovery{};
  std::uint8_t isolated_channels = 0;                         // bit c: mux channel c cut off, its slave held the bus
  bool bus_held = false;                                      // held with no channel connected
  std::array<SensorChipReport, fusion::kMaxSensors> chips{};  // per sensor, in config order
};

// What other threads may ask of the sampler; executed at the start of the next cycle.
struct SamplerCommand {
  enum class Kind : std::uint8_t { reset_filter, set_calibration } kind = Kind::reset_filter;
  int sensor = 0;
  fusion::SensorCalibration calibration{};
};

class Sampler {
 public:
  static constexpr std::size_t kRecordQueueCapacity = 512;
  static constexpr std::size_t kCommandQueueCapacity = 16;
  using RecordQueue = SpscQueue<CycleRecord, kRecordQueueCapacity>;
  using CommandQueue = SpscQueue<SamplerCommand, kCommandQueueCapacity>;

  Sampler(hal::ImuArrayReader& reader, AccountingBus& bus, fusion::BoardEstimator& estimator, const hal::Clock& clock,
          hal::Sleeper& recovery_sleeper, SamplerOptions options);
  ~Sampler();
  Sampler(const Sampler&) = delete;
  Sampler& operator=(const Sampler&) = delete;

  void start();
  void stop();  // joins the thread; safe to call twice

  RecordQueue& records() { return records_; }
  // Where the publisher waits for records (rung after a push: always, or only for a parked
  // publisher, as ring_every_cycle says).
  HandoffDoorbell& doorbell() { return doorbell_; }
  // Single producer: only one thread (the service's control thread) may push commands.
  bool post(const SamplerCommand& command) { return commands_.try_push(command); }

  // Cycles completed: the watchdog is fed only while this advances.
  std::uint64_t progress() const { return progress_.load(std::memory_order_acquire); }
  // Data-ready mode: cycles that ran on the timer because no edge came in time.
  std::uint64_t missed_data_ready_edges() const { return missed_edges_.load(std::memory_order_relaxed); }
  // Data-ready mode: edges that came too soon after the last one to be a new period (another
  // chip on the line, a glitch, or a backlog after a late cycle), and repeated samples (read
  // before, per INT_STATUS or identical bytes) that were not fused.
  std::uint64_t ignored_data_ready_edges() const { return ignored_edges_.load(std::memory_order_relaxed); }
  std::uint64_t repeated_samples() const { return repeated_samples_.load(std::memory_order_relaxed); }
  const LoopStatistics& loop_statistics_for_test() const { return loop_; }
  bool running() const { return running_.load(std::memory_order_acquire); }
  // Set once the thread has applied its real-time settings (read after progress() > 0).
  const RealtimeOutcome& realtime_outcome() const { return realtime_outcome_; }
  SamplerEvents events() const;

  // Runs `cycles` cycles on the calling thread without sleeping between them (tests and the
  // offline simulation step a ManualClock themselves through the reader's clock).
  void run_cycles_for_test(int cycles);
  // Runs `cycles` data-ready paced cycles on the calling thread, exactly as the thread does
  // (waits on the line, times and overruns on `clock`): with a simulated board whose lines
  // wait through a ManualClockSleeper, in simulated time only.
  void run_data_ready_cycles_for_test(int cycles);

 private:
  struct SensorHealthState {
    SensorState state = SensorState::ok;
    std::uint32_t consecutive_failures = 0;
    double next_retry_s = 0.0;
    double retry_interval_s = 1.0;
    double ok_since_s = -1e300;   // when it last came back
    bool needs_reset = false;     // failed frozen: only a re-initialisation brings it back
    bool reinitialising = false;  // a phased re-initialisation is waiting for the chip
  };
  struct AtomicEvents {
    std::atomic<std::uint64_t> sensor_failures{0}, sensor_retries{0}, sensor_recoveries{0}, sensor_resumes{0},
        mux_hangs{0}, mux_resets{0}, mux_reset_failures{0};
    // hal::kBusRecoveryCounterFields[i] of the reader's bus_recovery().
    std::array<std::atomic<std::uint64_t>, hal::kBusRecoveryCounterFields.size()> bus_recovery{};
    std::atomic<std::uint8_t> isolated_channels{0};
    std::atomic<bool> bus_held_now{false};
    // Per sensor: SensorChipReport packed (pack_chip) so that it is read whole.
    std::array<std::atomic<std::uint64_t>, fusion::kMaxSensors> chips{};
  };

  // Data-ready pacing, on clock_ (CLOCK_MONOTONIC in the service, as the edges' stamps).
  struct PaceState {
    std::int64_t period_ns = 0;
    std::int64_t deadline_ns = 0;
    std::int64_t last_edge_ns = 0;
    bool have_edge = false;
  };
  PaceState start_pacing() const;
  void data_ready_cycle(PaceState& pace);
  // The reference's edge this cycle (ns on clock_), or -1 when none came in time.
  std::int64_t wait_for_reference(PaceState& pace);
  std::int64_t clock_ns() const;

  void thread_main();
  // reference_edge_s: the time of the reference's sample this cycle (data-ready), else NaN.
  void run_one_cycle(double wake_s, double deadline_s, double reference_edge_s);
  void time_and_filter_paced_sample(int k, double reference_edge_s);
  void apply_commands();
  void mark_failed(SensorHealthState& h, double now_s, bool frozen);
  void recover_mux(double now_s);
  void update_sensor_health(double now_s);
  // Copies the reader's recovery counters and the drivers' chip states into events_.
  void publish_hardware_state();
  static void bump(std::atomic<std::uint64_t>& counter) {
    counter.store(counter.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  // `now_s`: the cycle's end, its hand-off time (one clock read for the record and what follows).
  void fill_record(CycleRecord& record, double wake_s, double deadline_s, double cycle_start_bus_s, double now_s);

  hal::ImuArrayReader& reader_;
  AccountingBus& bus_;
  fusion::BoardEstimator& estimator_;
  const hal::Clock& clock_;
  hal::Sleeper& recovery_sleeper_;
  SamplerOptions options_;

  RecordQueue records_;
  HandoffDoorbell doorbell_;
  CommandQueue commands_;
  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> progress_{0};
  std::atomic<std::uint64_t> missed_edges_{0};
  std::atomic<std::uint64_t> ignored_edges_{0};
  std::atomic<std::uint64_t> repeated_samples_{0};
  RealtimeOutcome realtime_outcome_;

  // Owned by the sampling thread only.
  std::array<hal::SensorReading, fusion::kMaxSensors> readings_{};
  std::array<fusion::ImuSample, fusion::kMaxSensors> samples_{};
  std::array<SensorHealthState, fusion::kMaxSensors> health_{};
  int mux_failed_cycles_ = 0;
  double mux_next_reset_s_ = -1e300;
  double mux_reset_interval_s_ = 1.0;
  AtomicEvents events_;
  LoopStatistics loop_{};
  std::uint64_t cycle_ = 0;
  CycleRecord record_{};
  PaceState test_pace_{};  // run_data_ready_cycles_for_test's, kept across calls
};

}  // namespace imu::daemon
