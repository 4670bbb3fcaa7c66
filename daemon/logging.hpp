// spdlog set-up. Under systemd (stderr connected to the journal) lines carry the sd-daemon
// priority prefix "<N>" and no timestamp, since journald adds its own; on a terminal they
// carry a timestamp. Only non-real-time threads log.
#pragma once

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <unordered_map>

namespace imu::daemon {

// Installs the default logger ("imu-fusiond") on stderr.
void setup_logging(const std::string& level, bool force_journal_format = false);
// Parses trace|debug|info|warn|error|critical|off; throws std::invalid_argument otherwise.
spdlog::level::level_enum parse_log_level(const std::string& level);

// Lets the first `burst` messages of one key through per `period`, then counts the rest and
// reports how many were suppressed when the next period opens: a dead sensor cannot flood
// the journal. Not thread-safe: one instance per logging thread.
class RateLimitedLog {
 public:
  RateLimitedLog(int burst, std::chrono::steady_clock::duration period) : burst_(burst), period_(period) {}
  template <typename... Args>
  void log(const std::string& key, spdlog::level::level_enum level, spdlog::format_string_t<Args...> fmt,
           Args&&... args) {
    if (admit(key, level)) spdlog::log(level, fmt, std::forward<Args>(args)...);
  }
  std::uint64_t suppressed_total() const { return suppressed_total_; }

 private:
  bool admit(const std::string& key, spdlog::level::level_enum level);
  struct Window {
    std::chrono::steady_clock::time_point start;
    int count = 0;
    std::uint64_t suppressed = 0;
  };
  int burst_;
  std::chrono::steady_clock::duration period_;
  std::unordered_map<std::string, Window> windows_;
  std::uint64_t suppressed_total_ = 0;
};

}  // namespace imu::daemon
