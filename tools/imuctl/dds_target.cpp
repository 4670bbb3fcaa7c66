#include "tools/imuctl/dds_target.hpp"

namespace imu::tools {

CLI::Option* add_dds_target_options(CLI::App* sub, DdsTarget& target, const std::string& config_help) {
  CLI::Option* config = sub->add_option("--config,-c", target.config, config_help)->type_name("FILE");
  sub->add_option("--domain", target.domain_id, "DDS domain id (without --config)")
      ->check(CLI::Range(0, 232))
      ->excludes(config)
      ->capture_default_str();
  sub->add_option("--prefix", target.prefix, "Topic prefix (without --config)")
      ->excludes(config)
      ->capture_default_str();
  return config;
}

std::optional<daemon::Config> resolve_dds_target(DdsTarget& target) {
  if (target.config.empty()) return std::nullopt;
  daemon::Config config = daemon::load_config(target.config);
  target.domain_id = config.dds.domain_id;
  target.prefix = config.dds.topic_prefix;
  target.security = config.dds.security;
  return config;
}

}  // namespace imu::tools
