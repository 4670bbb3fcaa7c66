// imuctl: the operator's tool for imu-fusiond. See `imuctl --help`.
#include <algorithm>
#include <cstdio>
#include <map>

#include "tools/imuctl/command_registry.hpp"

namespace imu::tools {
std::vector<CommandEntry>& command_table() {
  static std::vector<CommandEntry> table;
  return table;
}
}  // namespace imu::tools

int main(int argc, char** argv) {
  using namespace imu::tools;
  CLI::App app{"imuctl - operate and analyse the imu-fusiond attitude service", "imuctl"};
  app.set_version_flag("--version", std::string("imuctl ") + IMU_VERSION);
  app.require_subcommand(1);

  auto& table = command_table();
  std::sort(table.begin(), table.end(), [](const CommandEntry& a, const CommandEntry& b) { return a.order < b.order; });
  std::map<const CLI::App*, CommandRunner> runners;
  for (auto& entry : table) {
    CLI::App* sub = nullptr;
    CommandRunner runner;
    {
      const auto before = app.get_subcommands({});
      runner = entry.setup(app);
      for (CLI::App* candidate : app.get_subcommands({})) {
        if (std::find(before.begin(), before.end(), candidate) == before.end()) sub = candidate;
      }
    }
    if (sub != nullptr) runners[sub] = std::move(runner);
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;  // every usage error exits 2, as the contract says
  }
  for (CLI::App* sub : app.get_subcommands()) {
    auto it = runners.find(sub);
    if (it != runners.end()) return it->second();
  }
  std::fprintf(stderr, "imuctl: no subcommand given; see imuctl --help\n");
  return kExitUsage;
}
