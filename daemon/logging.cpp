#include "daemon/logging.hpp"

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_sinks.h>

#include <cstdlib>
#include <memory>
#include <stdexcept>

namespace imu::daemon {
namespace {

// "<N>" sd-daemon(3) priority prefix from the spdlog level.
class JournalPriorityFlag final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    int priority = 6;  // LOG_INFO
    switch (msg.level) {
      case spdlog::level::trace:
      case spdlog::level::debug: priority = 7; break;
      case spdlog::level::info: priority = 6; break;
      case spdlog::level::warn: priority = 4; break;
      case spdlog::level::err: priority = 3; break;
      case spdlog::level::critical: priority = 2; break;
      default: break;
    }
    const char text[4] = {'<', static_cast<char>('0' + priority), '>', '\0'};
    dest.append(text, text + 3);
  }
  std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<JournalPriorityFlag>(); }
};

}  // namespace

spdlog::level::level_enum parse_log_level(const std::string& level) {
  if (level == "trace") return spdlog::level::trace;
  if (level == "debug") return spdlog::level::debug;
  if (level == "info") return spdlog::level::info;
  if (level == "warn") return spdlog::level::warn;
  if (level == "error") return spdlog::level::err;
  if (level == "critical") return spdlog::level::critical;
  if (level == "off") return spdlog::level::off;
  throw std::invalid_argument("log level '" + level + "': allowed trace, debug, info, warn, error, critical, off");
}

void setup_logging(const std::string& level, bool force_journal_format) {
  auto sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  auto logger = std::make_shared<spdlog::logger>("imu-fusiond", sink);
  auto formatter = std::make_unique<spdlog::pattern_formatter>();
  const bool journal = force_journal_format || std::getenv("JOURNAL_STREAM") != nullptr;
  if (journal) {
    formatter->add_flag<JournalPriorityFlag>('*').set_pattern("%*%v");
  } else {
    formatter->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ %v");
  }
  logger->set_formatter(std::move(formatter));
  logger->set_level(parse_log_level(level));
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(logger);
}

bool RateLimitedLog::admit(const std::string& key, spdlog::level::level_enum level) {
  const auto now = std::chrono::steady_clock::now();
  Window& w = windows_[key];
  if (w.count == 0 && w.suppressed == 0) w.start = now;
  if (now - w.start >= period_) {
    if (w.suppressed > 0) spdlog::log(level, "{}: {} similar messages suppressed", key, w.suppressed);
    w.start = now;
    w.count = 0;
    w.suppressed = 0;
  }
  if (w.count < burst_) {
    ++w.count;
    return true;
  }
  ++w.suppressed;
  ++suppressed_total_;
  return false;
}

}  // namespace imu::daemon
