#include "daemon/cycle_record.hpp"

namespace imu::daemon {

const char* to_string(SensorState state) {
  switch (state) {
    case SensorState::ok: return "ok";
    case SensorState::suspect: return "suspect";
    case SensorState::excluded: return "excluded";
    case SensorState::failed: return "failed";
    case SensorState::absent: return "absent";
    case SensorState::retrying: return "retrying";
  }
  return "unknown";
}

}  // namespace imu::daemon
