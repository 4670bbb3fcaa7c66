// Ctrl-C (SIGINT) and SIGTERM end a long-running command (echo, record, view) at its next
// loop turn, so that it can still write or print what it has.
#pragma once

namespace imu::tools {

// Installs the handlers for SIGINT and SIGTERM (once per process is enough; again is harmless).
void install_stop_handlers();
// True once either signal has arrived.
bool stop_requested();

}  // namespace imu::tools
