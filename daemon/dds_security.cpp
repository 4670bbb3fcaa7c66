#include "daemon/dds_security.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <stdexcept>

namespace imu::daemon {

std::string default_security_plugin_directory() {
  Dl_info info{};
  // Any libddsc symbol tells where the library was loaded from (x86_64-linux-gnu,
  // aarch64-linux-gnu, ... — whatever this build runs on).
  if (dladdr(reinterpret_cast<const void*>(&dds_create_participant), &info) == 0 || info.dli_fname == nullptr)
    return {};
  const std::filesystem::path lib = std::filesystem::weakly_canonical(info.dli_fname);
  return (lib.parent_path() / "libddsc0debian").string();
}

std::string security_plugin_directory(const DdsSecurityConfig& security) {
  return security.plugin_directory.empty() ? default_security_plugin_directory() : security.plugin_directory;
}

void apply_dds_security(dds_qos_t* qos, const DdsSecurityConfig& security) {
  if (!security.enabled) return;
  const std::string dir = security_plugin_directory(security);
  if (dir.empty())
    throw std::runtime_error(
        "DDS Security: cannot find the directory of libddsc to locate the security plugins; "
        "set dds.security.plugin_directory");
  struct Plugin {
    const char* prefix;  // property prefix
    const char* file;
    const char* init;
    const char* finalize;
  };
  const Plugin plugins[] = {
      {"dds.sec.auth", "libdds_security_auth.so", "init_authentication", "finalize_authentication"},
      {"dds.sec.access", "libdds_security_ac.so", "init_access_control", "finalize_access_control"},
      {"dds.sec.crypto", "libdds_security_crypto.so", "init_crypto", "finalize_crypto"}};
  for (const Plugin& p : plugins) {
    const std::string path = (std::filesystem::path(dir) / p.file).string();
    std::error_code ec;
    if (!std::filesystem::exists(path, ec))
      throw std::runtime_error("DDS Security: plugin " + path + " does not exist (dds.security.plugin_directory" +
                               (security.plugin_directory.empty() ? " unset, found at run time" : "") +
                               "); on Debian it comes with libddsc0debian");
    const std::string prefix = p.prefix;
    dds_qset_prop(qos, (prefix + ".library.path").c_str(), path.c_str());
    dds_qset_prop(qos, (prefix + ".library.init").c_str(), p.init);
    dds_qset_prop(qos, (prefix + ".library.finalize").c_str(), p.finalize);
  }
  // Cyclone reads each document itself; "file:" + an absolute path (the loader made it so).
  const auto uri = [](const std::string& path) {
    return "file:" + std::filesystem::absolute(path).lexically_normal().string();
  };
  dds_qset_prop(qos, "dds.sec.auth.identity_ca", uri(security.identity_ca).c_str());
  dds_qset_prop(qos, "dds.sec.auth.identity_certificate", uri(security.identity_certificate).c_str());
  dds_qset_prop(qos, "dds.sec.auth.private_key", uri(security.private_key).c_str());
  dds_qset_prop(qos, "dds.sec.access.permissions_ca", uri(security.permissions_ca).c_str());
  dds_qset_prop(qos, "dds.sec.access.governance", uri(security.governance).c_str());
  dds_qset_prop(qos, "dds.sec.access.permissions", uri(security.permissions).c_str());
}

}  // namespace imu::daemon
