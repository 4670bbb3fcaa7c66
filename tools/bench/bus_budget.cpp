// The I2C bus budget of the board (issue 7): bus time per sampling cycle and the highest rate
// the wire allows, for 1..4 sensors with and without magnetometers at 100 kHz and 400 kHz.
//
//   bus_budget
//
// Two columns per case: the model (hal/bus_timing.hpp: 9 clocks a byte plus START/STOP) and
// what the register-level simulated bus counted while the real drivers (ImuArrayReader on
// the TCA9548A + MPU-9250 models) read 200 cycles. They must agree; a difference means the
// drivers put more on the wire than the model says. The daemon refuses a rate that needs more
// than 80 % of the wire (software gaps between transfers need the rest).
#include <cstdio>
#include <vector>

#include "hal/bus_timing.hpp"
#include "hal/clock.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/sleeper.hpp"
#include "hal/tca9548a.hpp"

namespace {

using namespace imu;

// Wire time per cycle the simulated bus measured for `sensors` sensors.
double simulated_cycle_wire_time_s(int sensors, bool magnetometers, double bus_hz) {
  hal::ManualClock clock(0.0);
  hal::sim::BoardPhysics physics(hal::sim::SimulationParams{});
  auto wiring = hal::sim::thesis_board_wiring();
  wiring.resize(static_cast<std::size_t>(sensors));
  hal::sim::SimulatedBoard board(wiring, physics, clock, bus_hz);
  hal::Tca9548a mux(board.bus(), 0x70, nullptr);
  hal::Mpu9250Config chip;
  chip.magnetometer = magnetometers;
  auto sensor_configs = hal::thesis_board_sensors(chip);
  sensor_configs.resize(static_cast<std::size_t>(sensors));
  hal::ImuArrayReader reader(board.bus(), &mux, sensor_configs);
  hal::ManualClockSleeper sleeper(clock);
  reader.initialise(sleeper);
  std::vector<hal::SensorReading> readings(static_cast<std::size_t>(sensors));
  for (int i = 0; i < 20; ++i) {  // settle: first magnetometer samples, mux cache
    clock.advance(0.01);
    reader.read_cycle(readings, clock);
  }
  const double before_s = board.simulated_bus().counters().wire_time_s;
  constexpr int kCycles = 200;
  for (int i = 0; i < kCycles; ++i) {
    clock.advance(0.01);
    reader.read_cycle(readings, clock);
  }
  return (board.simulated_bus().counters().wire_time_s - before_s) / kCycles;
}

}  // namespace

int main() {
  std::printf(
      "I2C bus budget per sampling cycle (model = 9 clocks/byte + START/STOP; sim = measured on the\n"
      "simulated bus with the real drivers, 200 cycles; max = 1/wire time; daemon limit = 80 %% of max)\n\n");
  std::printf("%7s %4s %8s | %12s %12s | %10s %14s\n", "sensors", "mag", "bus_kHz", "model_us", "sim_us", "max_Hz",
              "daemon_max_Hz");
  for (const double bus_hz : {hal::kStandardModeHz, hal::kFastModeHz}) {
    for (const bool mag : {false, true}) {
      for (int n = 1; n <= 4; ++n) {
        const hal::CycleShape shape = hal::board_cycle_shape(n, mag, true);
        const double model_s = hal::cycle_wire_time_s(shape, bus_hz);
        const double sim_s = simulated_cycle_wire_time_s(n, mag, bus_hz);
        std::printf("%7d %4s %8.0f | %12.1f %12.1f | %10.1f %14.1f\n", n, mag ? "on" : "off", bus_hz / 1e3,
                    model_s * 1e6, sim_s * 1e6, 1.0 / model_s, 0.8 / model_s);
      }
    }
  }
  return 0;
}
