#include "daemon/systemd_notify.hpp"

#include <systemd/sd-daemon.h>

#include <cstdint>
#include <cstdlib>

namespace imu::daemon {

SystemdNotifier::SystemdNotifier() {
  enabled_ = std::getenv("NOTIFY_SOCKET") != nullptr;
  std::uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0) watchdog_interval_s_ = static_cast<double>(usec) * 1e-6;
}

void SystemdNotifier::ready(const std::string& status) {
  if (enabled_) sd_notifyf(0, "READY=1\nSTATUS=%s", status.c_str());
}
void SystemdNotifier::status(const std::string& status) {
  if (enabled_) sd_notifyf(0, "STATUS=%s", status.c_str());
}
void SystemdNotifier::watchdog() {
  if (enabled_) sd_notify(0, "WATCHDOG=1");
}
void SystemdNotifier::reloading() {
  if (enabled_) sd_notify(0, "RELOADING=1");
}
void SystemdNotifier::stopping() {
  if (enabled_) sd_notify(0, "STOPPING=1");
}

}  // namespace imu::daemon
