#include "hal/imu_array_reader.hpp"

#include <algorithm>
#include <cerrno>
#include <stdexcept>

namespace imu::hal {

std::vector<ArraySensorConfig> thesis_board_sensors(const Mpu9250Config& chip) {
  return {
      {"imu0", 2, 0x68, chip},
      {"imu1", 4, 0x68, chip},
      {"imu2", 5, 0x68, chip},
      {"imu3", 7, 0x68, chip},
  };
}

ImuArrayReader::ImuArrayReader(I2cBus& bus, Tca9548a* mux, std::vector<ArraySensorConfig> sensors)
    : bus_(bus), mux_(mux) {
  if (sensors.size() > static_cast<std::size_t>(fusion::kMaxSensors)) {
    throw std::invalid_argument("ImuArrayReader: more than " + std::to_string(fusion::kMaxSensors) + " sensors");
  }
  for (std::size_t i = 0; i < sensors.size(); ++i) {
    const ArraySensorConfig& a = sensors[i];
    const std::string who = "ImuArrayReader: sensor " + std::to_string(i) + " (" + a.name + "): ";
    if (a.mux_channel < -1 || a.mux_channel >= Tca9548a::kChannelCount) {
      throw std::invalid_argument(who + "mux channel " + std::to_string(a.mux_channel) + " out of range 0..7");
    }
    if (a.mux_channel >= 0 && mux_ == nullptr) {
      throw std::invalid_argument(who + "has a mux channel but the board has no mux");
    }
    if (a.address > 0x7F) throw std::invalid_argument(who + "address is not 7-bit");
    if (validate(a.chip)) throw std::invalid_argument(who + "invalid chip configuration");
    // Devices on the root segment are visible whatever the mux selects, so they clash with
    // devices on every channel; devices on one channel clash with each other.
    for (std::size_t j = 0; j < i; ++j) {
      const ArraySensorConfig& b = sensors[j];
      const bool same_segment = a.mux_channel == b.mux_channel || a.mux_channel < 0 || b.mux_channel < 0;
      if (!same_segment) continue;
      if (a.address == b.address) {
        throw std::invalid_argument(who + "same address as sensor " + std::to_string(j) + " on a shared bus segment");
      }
      if (a.chip.magnetometer && b.chip.magnetometer) {
        throw std::invalid_argument(who + "its AK8963 (0x0C) would clash with sensor " + std::to_string(j) +
                                    "'s on a shared bus segment");
      }
    }
  }
  sensors_.reserve(sensors.size());
  for (auto& a : sensors) {
    const std::uint16_t address = a.address;
    sensors_.push_back(Slot{std::move(a), Mpu9250(bus_, address), false, {}, {}});
    sensors_.back().init.error = errno_error(ENODEV);  // until initialise()
  }
}

std::error_code ImuArrayReader::select(const Slot& slot) {
  if (slot.config.mux_channel < 0 || mux_ == nullptr) return {};
  return mux_->select(slot.config.mux_channel);
}

std::vector<SensorInitResult> ImuArrayReader::initialise(Sleeper& sleeper) {
  if (mux_ != nullptr) mux_->invalidate_cache();  // whatever state it was left in
  std::vector<SensorInitResult> results;
  results.reserve(sensors_.size());
  for (int k = 0; k < sensor_count(); ++k) results.push_back(reinitialise(k, sleeper));
  return results;
}

SensorInitResult ImuArrayReader::reinitialise(int sensor, Sleeper& sleeper) {
  Slot& slot = sensors_.at(static_cast<std::size_t>(sensor));
  slot.ready = false;
  SensorInitResult result;
  result.error = select(slot);
  if (!result.error) result.error = slot.device.initialise(slot.config.chip, sleeper);
  if (result.error && mux_ != nullptr) mux_->invalidate_cache();
  result.chip = slot.device.chip_kind();
  result.magnetometer_active = !result.error && slot.device.magnetometer_active();
  result.magnetometer_error = slot.device.magnetometer_error();
  slot.ready = !result.error;
  slot.init = result;
  return result;
}

std::error_code ImuArrayReader::begin_reinitialise(int sensor, double now_s) {
  Slot& slot = sensors_.at(static_cast<std::size_t>(sensor));
  slot.ready = false;
  std::error_code ec = select(slot);
  if (!ec) ec = slot.device.begin_initialise(slot.config.chip, now_s);
  if (ec) {
    if (mux_ != nullptr) mux_->invalidate_cache();
    slot.init.error = ec;
  }
  return ec;
}

std::error_code ImuArrayReader::continue_reinitialise(int sensor, double now_s, Sleeper& sleeper) {
  Slot& slot = sensors_.at(static_cast<std::size_t>(sensor));
  if (!slot.device.initialising()) return slot.ready ? std::error_code{} : slot.init.error;
  if (now_s < slot.device.initialise_due_s()) return errno_error(EINPROGRESS);
  std::error_code ec = select(slot);
  if (!ec) ec = slot.device.continue_initialise(now_s, sleeper);
  if (ec == std::errc::operation_in_progress) return ec;
  if (ec && mux_ != nullptr) mux_->invalidate_cache();
  SensorInitResult result;
  result.error = ec;
  result.chip = slot.device.chip_kind();
  result.magnetometer_active = !ec && slot.device.magnetometer_active();
  result.magnetometer_error = slot.device.magnetometer_error();
  slot.ready = !ec;
  slot.init = result;
  if (!ec) slot.counters.consecutive_failures = 0;
  return ec;
}

std::error_code ImuArrayReader::resume(int sensor) {
  Slot& slot = sensors_.at(static_cast<std::size_t>(sensor));
  if (!slot.device.initialised()) return errno_error(ENODEV);
  std::error_code ec = select(slot);
  if (!ec) ec = slot.device.verify_configuration();
  if (ec) {
    if (mux_ != nullptr) mux_->invalidate_cache();
    return ec;
  }
  slot.ready = true;
  slot.counters.consecutive_failures = 0;
  return {};
}

std::error_code ImuArrayReader::probe(int sensor) {
  Slot& slot = sensors_.at(static_cast<std::size_t>(sensor));
  std::error_code ec = select(slot);
  ChipKind kind = ChipKind::unknown;
  if (!ec) ec = slot.device.probe(kind);
  if (ec && mux_ != nullptr) mux_->invalidate_cache();
  return ec;
}

std::error_code ImuArrayReader::reset_mux(Sleeper& sleeper) {
  if (mux_ == nullptr) return errno_error(ENOTSUP);
  const std::error_code ec = mux_->reset(sleeper);
  if (!ec) ++mux_resets_;
  return ec;
}

void ImuArrayReader::count_error(Slot& slot, const std::error_code& ec) {
  ++slot.counters.errors;
  if (is_nack(ec)) ++slot.counters.nacks;
  if (ec == std::errc::timed_out) ++slot.counters.timeouts;
  slot.counters.last_errno = ec.value();
  // The mux may have been reset by the same glitch: select again next time.
  if (mux_ != nullptr) mux_->invalidate_cache();
}

int ImuArrayReader::read_cycle(std::span<SensorReading> out, const Clock& clock) {
  const std::size_t n = std::min(out.size(), sensors_.size());
  int valid = 0;
  last_mux_sensors_ = 0;
  last_mux_failures_ = 0;
  for (std::size_t k = 0; k < n; ++k) {
    Slot& slot = sensors_[k];
    SensorReading& r = out[k];
    r.error.clear();
    r.status = Mpu9250Status{};
    r.status.chip = slot.init.chip;
    r.sample.has_gyro = r.sample.has_accel = r.sample.has_mag = r.sample.has_temperature = false;
    SensorCounters& c = slot.counters;
    ++c.cycles;

    if (!slot.ready) {
      r.error = slot.init.error;
      r.sample.t_s = clock.now_s();
      ++c.skipped;
      ++c.consecutive_failures;
      continue;
    }
    if (slot.config.mux_channel >= 0 && mux_ != nullptr) ++last_mux_sensors_;  // ready ones only
    if (const std::error_code ec = select(slot)) {
      r.error = ec;
      r.sample.t_s = clock.now_s();
      count_error(slot, ec);
      ++c.mux_errors;
      ++last_mux_failures_;
      ++c.consecutive_failures;
      continue;
    }
    const std::error_code burst = slot.device.read_accel_gyro(r.sample, r.status);
    r.sample.t_s = clock.now_s();  // right after the burst: the closest to when it was latched
    if (burst) {
      r.error = burst;
      count_error(slot, burst);
      ++c.consecutive_failures;
      continue;
    }
    if (const std::error_code mag = slot.device.read_magnetometer(r.sample, r.status)) {
      r.error = mag;
      count_error(slot, mag);
      ++c.mag_errors;
    }
    ++c.good_reads;
    c.consecutive_failures = 0;
    if (r.status.stale) ++c.stale_reads;
    if (r.status.mag_fresh) ++c.mag_samples;
    if (r.status.mag_overflow) ++c.mag_overflows;
    ++valid;
  }
  return valid;
}

void ImuArrayReader::reset_counters() {
  for (Slot& s : sensors_) s.counters = SensorCounters{};
}

CycleShape ImuArrayReader::cycle_shape() const {
  CycleShape shape;
  // The channel left selected at the end of a cycle is the last mux sensor's; the next
  // cycle's first select is free only if it is the same channel.
  int current = -1;
  for (const Slot& s : sensors_) {
    if (s.config.mux_channel >= 0) current = s.config.mux_channel;
  }
  for (const Slot& s : sensors_) {
    ++shape.sensors;
    const bool initialised = s.device.initialised();
    if (initialised ? s.device.magnetometer_active() : s.config.chip.magnetometer) {
      ++shape.magnetometers;
    }
    if (mux_ != nullptr && s.config.mux_channel >= 0 && s.config.mux_channel != current) {
      ++shape.mux_selects;
      current = s.config.mux_channel;
    }
  }
  return shape;
}

}  // namespace imu::hal
