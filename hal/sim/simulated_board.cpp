#include "hal/sim/simulated_board.hpp"

#include <algorithm>
#include <stdexcept>

namespace imu::hal::sim {

std::vector<SensorWiring> thesis_board_wiring() {
  return {
      {"imu0", 2, 0x68, 0x71, {176, 180, 166}},
      {"imu1", 4, 0x68, 0x71, {172, 175, 162}},
      {"imu2", 5, 0x68, 0x71, {180, 183, 170}},
      {"imu3", 7, 0x68, 0x71, {174, 178, 165}},
  };
}

namespace {
bool register_level(FaultKind kind) {
  return kind == FaultKind::disconnect || kind == FaultKind::stuck || kind == FaultKind::bus_errors;
}
}  // namespace

SimulatedBoard::SimulatedBoard(std::vector<SensorWiring> sensors, SignalSource& source,
                               const Clock& clock, double bus_speed_hz,
                               std::vector<FaultSpec> faults, const SimulatedBoardOptions& options)
    : clock_(clock),
      epoch_s_(clock.now_s()),
      options_(options),
      bus_(clock, epoch_s_, bus_speed_hz, options.seed),
      wiring_(std::move(sensors)) {
  if (wiring_.size() > static_cast<std::size_t>(fusion::kMaxSensors)) {
    throw std::invalid_argument("SimulatedBoard: too many sensors");
  }
  if (options_.has_mux) {
    mux_ = std::make_unique<Tca9548aModel>(options_.mux_address);
    bus_.attach_mux(*mux_, *mux_);
    mux_reset_.set_on_change([this](bool asserted) {
      mux_->faults().disconnected = asserted;  // held in reset: no answer
      if (asserted) mux_->reset();
    });
  }
  for (std::size_t k = 0; k < wiring_.size(); ++k) {
    const SensorWiring& w = wiring_[k];
    if (w.mux_channel < -1 || w.mux_channel > 7) {
      throw std::invalid_argument("SimulatedBoard: sensor " + w.name + ": channel out of range");
    }
    if (w.mux_channel >= 0 && !mux_) {
      throw std::invalid_argument("SimulatedBoard: sensor " + w.name + ": channel but no mux");
    }
    Mpu9250ModelOptions mo;
    mo.sensor_index = static_cast<int>(k);
    mo.address = w.address;
    mo.who_am_i = w.who_am_i;
    mo.ak_fuse_rom = w.ak_fuse_rom;
    mo.reset_busy_s = options_.reset_busy_s;
    models_.push_back(std::make_unique<Mpu9250Model>(source, mo));
    bus_.attach(*models_.back(), w.mux_channel);
  }
  set_faults(std::move(faults));
  bus_.set_observer(this);
}

SimulatedBoard::~SimulatedBoard() { bus_.set_observer(nullptr); }

void SimulatedBoard::set_faults(std::vector<FaultSpec> faults) {
  faults_ = std::move(faults);
  managed_.assign(models_.size(), false);
  for (const FaultSpec& f : faults_) {
    if (!register_level(f.kind)) continue;
    for (std::size_t k = 0; k < models_.size(); ++k) {
      if (f.sensor < 0 || f.sensor == static_cast<int>(k)) managed_[k] = true;
    }
  }
}

void SimulatedBoard::before_transfer(double t_s) {
  for (std::size_t k = 0; k < models_.size(); ++k) {
    if (!managed_[k]) continue;
    DeviceFaults state;
    for (const FaultSpec& f : faults_) {
      if (!register_level(f.kind) || !fault_active(f, static_cast<int>(k), t_s)) continue;
      switch (f.kind) {
        case FaultKind::disconnect: state.disconnected = true; break;
        case FaultKind::stuck: state.frozen = true; break;
        case FaultKind::bus_errors:
          state.bus_error_rate = std::max(
              state.bus_error_rate, f.magnitude > 0.0 ? f.magnitude : options_.default_bus_error_rate);
          break;
        default: break;
      }
    }
    models_[k]->faults() = state;
  }
}

}  // namespace imu::hal::sim
