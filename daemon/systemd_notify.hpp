// sd_notify(3) messages: READY once the board and DDS are up, WATCHDOG fed from the sampling
// loop's progress, STATUS with rate and sensors, STOPPING/RELOADING. No-ops outside systemd.
#pragma once

#include <string>

namespace imu::daemon {

class SystemdNotifier {
 public:
  SystemdNotifier();
  bool under_systemd() const { return enabled_; }
  // Watchdog interval requested by the unit (WatchdogSec), 0 when none.
  double watchdog_interval_s() const { return watchdog_interval_s_; }
  void ready(const std::string& status);
  void status(const std::string& status);
  void watchdog();
  void reloading();
  void stopping();

 private:
  bool enabled_ = false;
  double watchdog_interval_s_ = 0.0;
};

}  // namespace imu::daemon
