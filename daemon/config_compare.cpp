// Comparing configs: every setting as "key.path" -> canonical text, the differences between two
// configs, and which of them SIGHUP may apply.
#include <type_traits>
#include <utility>

#include "daemon/config.hpp"
#include "daemon/config_schema.hpp"
#include "daemon/config_values.hpp"
#include "daemon/sim_config.hpp"

namespace imu::daemon {

using namespace config_detail;

namespace {

// ---- Flattener ---------------------------------------------------------------------------------

class Flattener {
 public:
  static constexpr bool kParsing = false;

  Flattener() { paths_.emplace_back(); }
  std::map<std::string, std::string> result;

  void real(const Key& k, const double& x, const RealLimits&) { put(k, format_real(x)); }
  template <class T>
  void integer(const Key& k, const T& x, const IntLimits&, IntStyle style) {
    if constexpr (std::is_unsigned_v<T>) {
      if (style == IntStyle::decimal) {
        put(k, std::to_string(x));
        return;
      }
    }
    put(k, format_int(static_cast<long long>(x), style));
  }
  void int_choice(const Key& k, const int& x, std::span<const int>, IntStyle style) { put(k, format_int(x, style)); }
  void boolean(const Key& k, const bool& x) { put(k, x ? "true" : "false"); }
  void text(const Key& k, const std::string& x, TextRule) { put(k, format_text(x)); }
  template <class E, std::size_t N>
  void choice(const Key& k, const E& x, const std::array<Named<E>, N>& names) {
    put(k, name_of(x, names));
  }
  void triple(const Key& k, const std::array<double, 3>& x, const RealLimits&, const char*) {
    put(k, format_triple(x));
  }
  void triple(const Key& k, const fusion::Vec3& x, const RealLimits&, const char*) {
    put(k, format_triple({x.x(), x.y(), x.z()}));
  }
  void optional_real(const Key& k, const std::optional<double>& x, const RealLimits&) {
    put(k, x ? format_real(*x) : "null");
  }
  void names(const Key& k, const std::vector<std::string>& xs, const std::vector<std::string>&) {
    put(k, format_names(xs));
  }
  template <class F>
  void section(const Key& k, F&& children) {
    paths_.push_back(join_path(paths_.back(), k.name));
    children();
    paths_.pop_back();
  }
  template <class T, class MakeDefault, class Element>
  void list(const Key& k, std::vector<T>& xs, std::size_t, std::size_t, MakeDefault&&, Element&& element) {
    const std::string path = join_path(paths_.back(), k.name);
    for (std::size_t i = 0; i < xs.size(); ++i) {
      paths_.push_back(path + "[" + std::to_string(i) + "]");
      element(xs[i], i);
      paths_.pop_back();
    }
  }

 private:
  void put(const Key& k, std::string value) { result[join_path(paths_.back(), k.name)] = std::move(value); }
  std::vector<std::string> paths_;
};

}  // namespace

std::map<std::string, std::string> flatten_config(const Config& config) {
  Config c = config;
  Flattener f;
  describe_config(f, c);
  return std::move(f.result);
}

bool is_live_reloadable(const std::string& key_path) {
  // Only what Service::reload() applies. The filter's parameters belong to the sampling thread's
  // estimator, built at start: they need a restart.
  return key_path == "logging.level" || key_path == "dds.health_period_s" || key_path == "storage.bias_save_period_s";
}

std::vector<ConfigChange> config_changes(const Config& running, const Config& reloaded) {
  const auto a = flatten_config(running);
  const auto b = flatten_config(reloaded);
  std::vector<ConfigChange> changes;
  auto ia = a.begin();
  auto ib = b.begin();
  const std::string absent = "(absent)";
  while (ia != a.end() || ib != b.end()) {
    if (ib == b.end() || (ia != a.end() && ia->first < ib->first)) {
      changes.push_back({ia->first, ia->second, absent, is_live_reloadable(ia->first)});
      ++ia;
    } else if (ia == a.end() || ib->first < ia->first) {
      changes.push_back({ib->first, absent, ib->second, is_live_reloadable(ib->first)});
      ++ib;
    } else {
      if (ia->second != ib->second)
        changes.push_back({ia->first, ia->second, ib->second, is_live_reloadable(ia->first)});
      ++ia;
      ++ib;
    }
  }
  return changes;
}

std::vector<std::string> reload_differences(const Config& running, const Config& reloaded,
                                            std::vector<std::string>* needs_restart) {
  std::vector<std::string> live;
  for (const auto& ch : config_changes(running, reloaded)) {
    std::string line = ch.key + ": " + ch.old_value + " -> " + ch.new_value;
    if (ch.live)
      live.push_back(std::move(line));
    else if (needs_restart)
      needs_restart->push_back(std::move(line));
  }
  return live;
}

}  // namespace imu::daemon
