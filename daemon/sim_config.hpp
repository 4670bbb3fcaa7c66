// The simulated board's part of the config (the sim: section): its values are the simulator's
// own parameter types, so this header, not daemon/config.hpp, brings them in. Include it where
// config.sim.params() is read or written, or where a simulated board is built from a config.
#pragma once

#include "daemon/config.hpp"
#include "hal/sim/simulation_params.hpp"

namespace imu::daemon {

// sim.params() with sensors filled from board.sensors (name, position, R_board_from_sensor).
hal::sim::SimulationParams simulation_params(const Config& config);

}  // namespace imu::daemon
