#include "daemon/sampler.hpp"

#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <limits>

#include "ImuFusion.h"

namespace imu::daemon {
namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

timespec to_timespec(std::int64_t ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(ns % kNsPerS);
  return ts;
}

SensorState from_array_state(fusion::SensorState state) {
  switch (state) {
    case fusion::SensorState::ok: return SensorState::ok;
    case fusion::SensorState::suspect: return SensorState::suspect;
    case fusion::SensorState::excluded: return SensorState::excluded;
    case fusion::SensorState::missing: return SensorState::absent;
  }
  return SensorState::absent;
}

void copy3(double (&out)[3], const fusion::Vec3& v) {
  out[0] = v.x();
  out[1] = v.y();
  out[2] = v.z();
}

std::uint64_t pack_chip(const SensorChipReport& c) {
  return (c.initialised ? 1ULL : 0ULL) | (std::uint64_t{static_cast<std::uint8_t>(c.chip)} << 8) |
         (std::uint64_t{c.who_am_i} << 16) | (std::uint64_t{static_cast<std::uint8_t>(c.magnetometer)} << 24) |
         (std::uint64_t{c.magnetometer_wia} << 32);
}

SensorChipReport unpack_chip(std::uint64_t v) {
  const auto byte = [v](int shift) { return static_cast<std::uint8_t>((v >> shift) & 0xFFU); };
  SensorChipReport c;
  c.initialised = (v & 1U) != 0;
  c.chip = static_cast<hal::ChipKind>(byte(8));
  c.who_am_i = byte(16);
  c.magnetometer = static_cast<hal::MagnetometerState>(byte(24));
  c.magnetometer_wia = byte(32);
  return c;
}

}  // namespace

Sampler::Sampler(hal::ImuArrayReader& reader, AccountingBus& bus, fusion::BoardEstimator& estimator,
                 const hal::Clock& clock, hal::Sleeper& recovery_sleeper, SamplerOptions options)
    : reader_(reader),
      bus_(bus),
      estimator_(estimator),
      clock_(clock),
      recovery_sleeper_(recovery_sleeper),
      options_(options),
      doorbell_(!options.ring_every_cycle) {
  mux_reset_interval_s_ = options_.retry_period_s;
  for (int k = 0; k < reader_.sensor_count(); ++k) {
    SensorHealthState& h = health_[static_cast<std::size_t>(k)];
    h.retry_interval_s = options_.retry_period_s;
    if (!reader_.sensor_ready(k)) {
      bump(events_.sensor_failures);
      h.state = SensorState::failed;
      h.next_retry_s = clock_.now_s() + options_.retry_period_s;
    }
  }
  publish_hardware_state();
}

Sampler::~Sampler() { stop(); }

void Sampler::start() {
  stop_requested_ = false;
  thread_ = std::thread([this] { thread_main(); });
}

void Sampler::stop() {
  stop_requested_ = true;
  if (thread_.joinable()) thread_.join();
}

std::int64_t Sampler::clock_ns() const { return std::llround(clock_.now_s() * 1e9); }

Sampler::PaceState Sampler::start_pacing() const {
  PaceState pace;
  pace.period_ns = static_cast<std::int64_t>(std::llround(1e9 / options_.rate_hz));
  pace.deadline_ns = clock_ns() + pace.period_ns;
  return pace;
}

std::int64_t Sampler::wait_for_reference(PaceState& pace) {
  // Wait for the reference's edge until half a period past the expected time. An edge less
  // than half a period after the last one taken is no new period (another chip's pulse on
  // the line, a glitch): wait on. Edges queued while a late cycle ran: the latest is taken,
  // so that one cycle follows one period. Bounded: kMaxEdges edges a cycle.
  constexpr int kMaxEdges = 16;
  const std::int64_t period = pace.period_ns;
  std::int64_t edge_ns = -1;
  for (int i = 0; i < kMaxEdges; ++i) {
    const std::int64_t wait_ns =
        edge_ns >= 0 ? 0 : std::max<std::int64_t>(0, pace.deadline_ns + period / 2 - clock_ns());
    hal::GpioEdgeEvent event{};
    if (options_.data_ready->wait_edge(std::chrono::nanoseconds(wait_ns), event)) break;
    // The kernel's edge timestamp (CLOCK_MONOTONIC) when it is plausible, else the wake.
    const std::int64_t now_ns = clock_ns();
    const bool stamp_ok =
        event.timestamp_ns > 0 && event.timestamp_ns <= now_ns && now_ns - event.timestamp_ns < 2 * period;
    const std::int64_t t_ns = stamp_ok ? event.timestamp_ns : now_ns;
    const std::int64_t since_ns = t_ns - (edge_ns >= 0 ? edge_ns : pace.last_edge_ns);
    if ((edge_ns >= 0 || pace.have_edge) && since_ns < period / 2) {
      ignored_edges_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    if (edge_ns >= 0) ignored_edges_.fetch_add(1, std::memory_order_relaxed);  // a backlog: skipped
    edge_ns = t_ns;
  }
  return edge_ns;
}

void Sampler::data_ready_cycle(PaceState& pace) {
  // An edge makes its own time this cycle's deadline (so period_error is the edge-to-wake
  // latency); a missed edge (dead line, chip reset) runs the cycle on the timer's pace, half
  // a period late, without counting overruns.
  const std::int64_t edge_ns = wait_for_reference(pace);
  if (edge_ns >= 0) {
    pace.deadline_ns = edge_ns;
    pace.last_edge_ns = edge_ns;
    pace.have_edge = true;
  } else {
    missed_edges_.fetch_add(1, std::memory_order_relaxed);
  }
  const std::int64_t wake_ns = clock_ns();
  run_one_cycle(static_cast<double>(wake_ns) * 1e-9, static_cast<double>(pace.deadline_ns) * 1e-9,
                edge_ns >= 0 ? static_cast<double>(edge_ns) * 1e-9 : std::numeric_limits<double>::quiet_NaN());
  pace.deadline_ns += pace.period_ns;
  const std::int64_t now_ns = clock_ns();
  if (now_ns > pace.deadline_ns) {
    ++loop_.overruns;
    pace.deadline_ns = now_ns + pace.period_ns;
  }
}

void Sampler::thread_main() {
  name_current_thread("imu-sampler");
  make_current_thread_realtime(options_.realtime, realtime_outcome_);
  prefault_stack(64 * 1024);
  running_.store(true, std::memory_order_release);
  if (options_.data_ready != nullptr) {
    PaceState pace = start_pacing();
    while (!stop_requested_.load(std::memory_order_acquire)) data_ready_cycle(pace);
    running_.store(false, std::memory_order_release);
    return;
  }
  const auto period_ns = static_cast<std::int64_t>(std::llround(1e9 / options_.rate_hz));
  std::int64_t deadline_ns = monotonic_ns() + period_ns;
  while (!stop_requested_.load(std::memory_order_acquire)) {
    const timespec ts = to_timespec(deadline_ns);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      if (stop_requested_.load(std::memory_order_acquire)) break;
    }
    const std::int64_t wake_ns = monotonic_ns();
    run_one_cycle(static_cast<double>(wake_ns) * 1e-9, static_cast<double>(deadline_ns) * 1e-9,
                  std::numeric_limits<double>::quiet_NaN());
    deadline_ns += period_ns;
    const std::int64_t now_ns = monotonic_ns();
    if (now_ns > deadline_ns) {
      // Late by more than a period: count it and restart the schedule from now instead of
      // running a burst of catch-up cycles with stale timing.
      ++loop_.overruns;
      deadline_ns = now_ns + period_ns;
    }
  }
  running_.store(false, std::memory_order_release);
}

void Sampler::run_cycles_for_test(int cycles) {
  for (int i = 0; i < cycles; ++i) {
    const double now = clock_.now_s();
    run_one_cycle(now, now, std::numeric_limits<double>::quiet_NaN());
  }
}

void Sampler::run_data_ready_cycles_for_test(int cycles) {
  if (options_.data_ready == nullptr) return;
  if (test_pace_.period_ns == 0) test_pace_ = start_pacing();
  for (int i = 0; i < cycles; ++i) data_ready_cycle(test_pace_);
}

void Sampler::apply_commands() {
  SamplerCommand command;
  for (int i = 0; i < static_cast<int>(kCommandQueueCapacity) && commands_.try_pop(command); ++i) {
    switch (command.kind) {
      case SamplerCommand::Kind::reset_filter: estimator_.reset_filter(); break;
      case SamplerCommand::Kind::set_calibration:
        estimator_.set_calibration(command.sensor, command.calibration);
        break;
    }
  }
}

// Data-ready mode: the sample's time is its latch instant — the reference's edge for the
// reference, else the read less half the chip's sample period (it latched within one period
// before the read); a sample read before (INT_STATUS says nothing new, or the same bytes) is
// not fused again. docs/design/data-ready.md.
void Sampler::time_and_filter_paced_sample(int k, double reference_edge_s) {
  const auto ku = static_cast<std::size_t>(k);
  fusion::ImuSample& sample = samples_[ku];
  const hal::SensorReading& reading = readings_[ku];
  if (!sample.has_gyro && !sample.has_accel) return;
  const bool repeated = reading.status.new_sample_known ? !reading.status.new_sample : reading.status.stale;
  if (repeated) {
    sample.has_gyro = sample.has_accel = sample.has_temperature = false;  // the field may be new
    repeated_samples_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  if (k == options_.data_ready_sensor && std::isfinite(reference_edge_s)) {
    sample.t_s = reference_edge_s;
  } else {
    sample.t_s -= 0.5 / hal::output_data_rate_hz(reader_.sensor_config(k).chip);
  }
}

void Sampler::run_one_cycle(double wake_s, double deadline_s, double reference_edge_s) {
  apply_commands();
  const double bus_before_s = bus_.busy_time_s();
  const int n = reader_.sensor_count();
  reader_.read_cycle(std::span<hal::SensorReading>(readings_.data(), static_cast<std::size_t>(n)), clock_);
  for (int k = 0; k < n; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    const hal::SensorReading& reading = readings_[ku];
    SensorHealthState& h = health_[ku];
    fusion::ImuSample& sample = samples_[ku];
    // Frozen registers still read "successfully": the same bytes over and over, from a chip
    // whose bytes changed in most reads before (a chip quieter than one LSB repeats for real).
    const hal::Mpu9250& chip = reader_.device(k);
    const bool frozen = !reading.error && reading.status.data_valid &&
                        chip.consecutive_stale_reads() >= static_cast<std::uint32_t>(options_.frozen_read_limit) &&
                        chip.burst_change_rate_before_run() >= 0.5;
    const bool good = !reading.error && reading.status.data_valid && !frozen;
    if (good) {
      h.consecutive_failures = 0;
    } else if (h.state != SensorState::failed &&
               (frozen || ++h.consecutive_failures >= static_cast<std::uint32_t>(options_.error_limit))) {
      mark_failed(h, wake_s, frozen);
    }
    if (good && h.state != SensorState::failed) {
      sample = reading.sample;
      if (options_.data_ready != nullptr) time_and_filter_paced_sample(k, reference_edge_s);
    } else {
      sample = fusion::ImuSample{};
      sample.t_s = reading.sample.t_s;
    }
  }
  estimator_.update(std::span<const fusion::ImuSample>(samples_.data(), static_cast<std::size_t>(n)));
  const double now_s = clock_.now_s();
  fill_record(record_, wake_s, deadline_s, bus_before_s, now_s);
  recover_mux(now_s);
  update_sensor_health(now_s);
  publish_hardware_state();
  ++loop_.cycles;
  if (records_.try_push(record_)) {
    doorbell_.pushed();
  } else {
    ++loop_.queue_drops;
  }
  progress_.fetch_add(1, std::memory_order_release);
}

SamplerEvents Sampler::events() const {
  SamplerEvents e;
  e.sensor_failures = events_.sensor_failures.load(std::memory_order_relaxed);
  e.sensor_retries = events_.sensor_retries.load(std::memory_order_relaxed);
  e.sensor_recoveries = events_.sensor_recoveries.load(std::memory_order_relaxed);
  e.sensor_resumes = events_.sensor_resumes.load(std::memory_order_relaxed);
  e.mux_hangs = events_.mux_hangs.load(std::memory_order_relaxed);
  e.mux_resets = events_.mux_resets.load(std::memory_order_relaxed);
  e.mux_reset_failures = events_.mux_reset_failures.load(std::memory_order_relaxed);
  for (std::size_t i = 0; i < hal::kBusRecoveryCounterFields.size(); ++i)
    e.bus_recovery.*hal::kBusRecoveryCounterFields[i] = events_.bus_recovery[i].load(std::memory_order_relaxed);
  e.isolated_channels = events_.isolated_channels.load(std::memory_order_relaxed);
  e.bus_held = events_.bus_held_now.load(std::memory_order_relaxed);
  for (std::size_t k = 0; k < e.chips.size(); ++k)
    e.chips[k] = unpack_chip(events_.chips[k].load(std::memory_order_relaxed));
  return e;
}

void Sampler::publish_hardware_state() {
  constexpr auto relaxed = std::memory_order_relaxed;
  const hal::BusRecoveryCounters& b = reader_.bus_recovery();
  for (std::size_t i = 0; i < hal::kBusRecoveryCounterFields.size(); ++i)
    events_.bus_recovery[i].store(b.*hal::kBusRecoveryCounterFields[i], relaxed);
  events_.isolated_channels.store(reader_.isolated_channels(), relaxed);
  events_.bus_held_now.store(reader_.bus_held(), relaxed);
  for (int k = 0; k < reader_.sensor_count() && k < fusion::kMaxSensors; ++k) {
    const hal::Mpu9250& device = reader_.device(k);
    const SensorChipReport chip{device.initialised(), device.chip_kind(), device.who_am_i(),
                                device.magnetometer_state(), device.magnetometer_wia()};
    events_.chips[static_cast<std::size_t>(k)].store(pack_chip(chip), relaxed);
  }
}

void Sampler::mark_failed(SensorHealthState& h, double now_s, bool frozen) {
  // Failing again soon after coming back (a flapping connector): wait longer this time.
  if (now_s - h.ok_since_s < options_.retry_stable_s) {
    h.retry_interval_s = std::min(2.0 * h.retry_interval_s, options_.retry_max_s);
  } else {
    h.retry_interval_s = options_.retry_period_s;
  }
  h.state = SensorState::failed;
  h.needs_reset = h.needs_reset || frozen;
  h.next_retry_s = now_s + h.retry_interval_s;
  bump(events_.sensor_failures);
}

void Sampler::recover_mux(double now_s) {
  if (!reader_.has_mux()) return;
  const int routed = reader_.last_cycle_mux_sensors();
  if (routed == 0 || reader_.last_cycle_mux_failures() < routed) {
    // Some channel could be selected: the mux answers.
    if (mux_failed_cycles_ > 0 && reader_.last_cycle_mux_failures() == 0)
      mux_reset_interval_s_ = options_.retry_period_s;
    if (routed > 0 && reader_.last_cycle_mux_failures() == 0) mux_failed_cycles_ = 0;
    return;
  }
  // No sensor behind the mux could be reached through it, cycle after cycle: a TCA9548A
  // that locked up answers nothing until its RESET line is pulsed.
  if (++mux_failed_cycles_ == options_.error_limit) bump(events_.mux_hangs);
  if (mux_failed_cycles_ < options_.error_limit || now_s < mux_next_reset_s_) return;
  if (reader_.reset_mux(recovery_sleeper_)) {
    bump(events_.mux_reset_failures);
  } else {
    bump(events_.mux_resets);
    // The sensors behind it lost nothing but their route: try them again at once.
    for (int k = 0; k < reader_.sensor_count(); ++k) {
      SensorHealthState& h = health_[static_cast<std::size_t>(k)];
      if (h.state == SensorState::failed && reader_.sensor_config(k).mux_channel >= 0) h.next_retry_s = now_s;
    }
  }
  mux_next_reset_s_ = now_s + mux_reset_interval_s_;
  mux_reset_interval_s_ = std::min(2.0 * mux_reset_interval_s_, options_.retry_max_s);
}

void Sampler::update_sensor_health(double now_s) {
  for (int k = 0; k < reader_.sensor_count(); ++k) {
    SensorHealthState& h = health_[static_cast<std::size_t>(k)];
    if (h.state != SensorState::failed) continue;
    bool recovered = false;
    if (h.reinitialising) {
      // The chip's reset and start-up waits pass while the loop runs on: nothing blocks.
      const std::error_code ec = reader_.continue_reinitialise(k, now_s, recovery_sleeper_);
      if (ec == std::errc::operation_in_progress) continue;
      h.reinitialising = false;
      recovered = !ec;
    } else {
      if (now_s < h.next_retry_s) continue;
      bump(events_.sensor_retries);
      // A cheap probe first (one transfer): only a sensor that answers again costs more. One
      // that kept its registers (a loose contact, a hung mux) resumes at once; one that lost
      // them, or froze, is reset and configured again over the next cycles.
      if (!reader_.probe(k)) {
        if (!h.needs_reset && !reader_.resume(k)) {
          recovered = true;
          bump(events_.sensor_resumes);
        } else if (!reader_.begin_reinitialise(k, now_s)) {
          h.reinitialising = true;
          continue;
        }
      }
    }
    const double after_s = clock_.now_s();
    if (recovered) {
      // Back on the bus; the array's probation (agreement for recovery_time_s) decides when it is
      // fused again, and a frozen chip that is still frozen fails again within frozen_read_limit.
      h.state = SensorState::ok;
      h.consecutive_failures = 0;
      h.needs_reset = false;
      h.ok_since_s = after_s;
      bump(events_.sensor_recoveries);
    } else {
      h.retry_interval_s = std::min(2.0 * h.retry_interval_s, options_.retry_max_s);
      h.next_retry_s = after_s + h.retry_interval_s;
    }
  }
}

void Sampler::fill_record(CycleRecord& r, double wake_s, double deadline_s, double bus_before_s, double now_s) {
  const fusion::AttitudeEstimate& e = estimator_.estimate();
  const fusion::BoardSample& b = estimator_.board_sample();
  r.cycle = cycle_++;
  r.t_s = b.t_s;
  r.initialised = e.initialised;
  const fusion::Quat q = e.q_world_from_board.normalized();
  r.q_world_from_board[0] = q.w();
  r.q_world_from_board[1] = q.x();
  r.q_world_from_board[2] = q.y();
  r.q_world_from_board[3] = q.z();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.attitude_cov_rad2[3 * i + j] = e.attitude_covariance_rad2(i, j);
  copy3(r.angular_velocity_radps, e.angular_velocity_radps);
  copy3(r.gyro_bias_radps, e.gyro_bias_radps);
  const int n = reader_.sensor_count();
  r.flags = attitude_flags(e, b, n);
  r.reset_counter = e.reset_counter;
  r.motion_resets = e.motion_resets;
  r.motion_bounded = e.motion_bounded;
  r.motion_switches = e.motion_switches;
  r.accel_recoveries = e.accel_recoveries;
  copy3(r.field_offset_uT, e.field_offset_uT);
  copy3(r.accel_mps2, b.accel_mps2);
  copy3(r.field_uT, b.field_uT);
  r.has_field = b.has_mag;
  r.gyro_noise_var_radps2 = b.gyro_noise_var_radps2;
  r.accel_noise_var_mps2sq = b.accel_noise_var_mps2sq;
  r.field_noise_var_uT2 = b.field_noise_var_uT2;
  r.sensors_used_mask = b.gyro_sensor_mask;
  r.sensor_count = n;
  for (int k = 0; k < n; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    SensorCycleData& s = r.sensors[ku];
    const hal::SensorReading& reading = readings_[ku];
    const fusion::ImuSample& c = samples_[ku];  // raw: the estimator calibrates it
    s.t_s = c.t_s;                              // the sample's time as fused (data-ready: its latch instant)
    copy3(s.gyro_radps, c.gyro_radps);
    copy3(s.accel_mps2, c.accel_mps2);
    copy3(s.field_uT, c.field_uT);
    s.temperature_degC = reading.sample.temperature_degC;
    s.has_gyro = c.has_gyro;
    s.has_accel = c.has_accel;
    s.has_mag = c.has_mag;
    const SensorState health_state = health_[ku].state;
    s.state = health_state == SensorState::failed ? SensorState::failed
                                                  : from_array_state(estimator_.array().sensor_state(k));
    const hal::SensorCounters& counters = reader_.counters(k);
    s.samples = counters.good_reads;
    s.read_errors = counters.errors;
    s.mag_overflows = counters.mag_overflows;
    s.rejections = estimator_.array().health(k).channel[0].rejections;
    for (std::size_t i = 0; i < 3; ++i) s.fused_share[i] = estimator_.array().health(k).channel[i].fused_share;
    s.last_errno = counters.last_errno;
    copy3(s.gyro_bias_radps, estimator_.sensor_gyro_bias_radps(k));
  }
  loop_.period_error_us = (wake_s - deadline_s) * 1e6;
  loop_.bus_time_us = (bus_.busy_time_s() - bus_before_s) * 1e6;
  loop_.cycle_time_us = (now_s - wake_s) * 1e6;
  loop_.handoff_s = now_s;
  r.loop = loop_;
}

}  // namespace imu::daemon
