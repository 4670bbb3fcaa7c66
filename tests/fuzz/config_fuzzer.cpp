// Any text given as a config is either accepted or refused with a ConfigError (the exit-78
// path with FILE:LINE:); nothing else may escape, crash or trip a sanitizer. An accepted
// config must also survive the round trip config_to_yaml -> parse_config.
#include <cstddef>
#include <cstdint>
#include <string>

#include "daemon/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 64 * 1024) return -1;  // a config is small; keep the fuzzer on the grammar
  const std::string text(reinterpret_cast<const char*>(data), size);
  imu::daemon::Config config;
  try {
    config = imu::daemon::parse_config(text, "fuzz.yaml");
  } catch (const imu::daemon::ConfigError& e) {
    const std::string message = e.what();
    if (message.rfind("fuzz.yaml", 0) != 0) __builtin_trap();  // errors name the file first
    return 0;
  }
  // What was accepted must be written back in a form that reads back.
  try {
    (void)imu::daemon::parse_config(imu::daemon::config_to_yaml(config, false), "roundtrip.yaml");
  } catch (const imu::daemon::ConfigError&) {
    __builtin_trap();
  }
  return 0;
}
