// DDS Security for Cyclone DDS: turns the config's dds.security section into the participant
// QoS properties (dds.sec.*) of the builtin plugins. Debian ships the plugins outside the
// default dlopen path (in libddsc0debian/ next to libddsc), so their directory is found at run
// time unless the config names one.
#pragma once

#include <dds/dds.h>

#include <string>

#include "daemon/config.hpp"

namespace imu::daemon {

// The directory of the libddsc this process uses + "/libddsc0debian" (dladdr), or "" when it
// cannot be found.
std::string default_security_plugin_directory();
// security.plugin_directory, or the default above when it is empty.
std::string security_plugin_directory(const DdsSecurityConfig& security);
// Sets the dds.sec.* properties on `qos` (auth/access/crypto library path, init, finalize; the
// six documents as file: URIs). Throws std::runtime_error when a plugin library is missing.
// Does nothing when security is not enabled.
void apply_dds_security(dds_qos_t* qos, const DdsSecurityConfig& security);

}  // namespace imu::daemon
