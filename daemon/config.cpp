// Configuration loading. One description of every section (the describe_* templates below)
// drives five visitors, so parsing, range checking, the commented default file, the key
// reference and the reload comparison can never disagree about a key:
//   Reader   YAML -> structs: structure, types, unknown keys; records where each key was
//   Checker  ranges and allowed values of every field (loaded or built in code)
//   Emitter  structs -> YAML, optionally commented
//   Flattener structs -> "key.path" -> canonical text (comparison, reload)
//   DocWriter the Markdown key reference
// Cross-key rules (unique names/channels, fault sensor indices, ...) are in check_relations().
#include "daemon/config.hpp"

#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <ostream>
#include <span>
#include <sstream>
#include <string_view>
#include <utility>

#include "fusion/rotation.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::daemon {

namespace {

std::string format_error(const std::string& file, int line, int column, const std::string& key_path,
                         const std::string& detail) {
  std::string s = file.empty() ? std::string("<config>") : file;
  if (line > 0) {
    s += ":" + std::to_string(line);
    if (column > 0) s += ":" + std::to_string(column);
  }
  s += ": ";
  if (!key_path.empty()) s += key_path + ": ";
  s += detail;
  return s;
}

}  // namespace

ConfigError::ConfigError(std::string file, int line, int column, std::string key_path, std::string detail)
    : std::runtime_error(format_error(file, line, column, key_path, detail)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      key_path_(std::move(key_path)),
      detail_(std::move(detail)) {}

namespace {

// ---- value specifications -------------------------------------------------------------------

struct Key {
  const char* name;
  const char* unit;  // "" = dimensionless / not a quantity
  const char* doc;
  bool required = false;
};

struct RealLimits {
  double min = -std::numeric_limits<double>::max();
  double max = std::numeric_limits<double>::max();
  bool min_open = false;        // min itself is not allowed
  bool allow_infinity = false;  // +.inf accepted (a fault that never ends)
};
constexpr RealLimits closed(double lo, double hi) { return {lo, hi, false, false}; }
constexpr RealLimits positive(double hi) { return {0.0, hi, true, false}; }

enum class IntStyle { decimal, hex, octal };

struct IntLimits {
  long long min;
  long long max;
};

enum class TextRule {
  any,           // anything, also empty
  nonempty,      // a path or device name
  name,          // sensor name
  no_space,      // frame id
  topic_prefix,  // DDS topic prefix
  socket_path,   // fits sockaddr_un.sun_path
  group,         // a Unix group name or ""
  path,          // a file or directory path, relative = to the config file's directory, or ""
};

template <class E>
struct Named {
  E value;
  const char* name;
};

constexpr std::array<Named<BoardKind>, 2> kBoardKinds{{{BoardKind::simulated, "simulated"},
                                                       {BoardKind::linux_i2c, "linux_i2c"}}};
constexpr std::array<Named<fusion::WorldFrame>, 2> kWorldFrames{
    {{fusion::WorldFrame::enu, "enu"}, {fusion::WorldFrame::ned, "ned"}}};
constexpr std::array<Named<LogLevel>, 5> kLogLevels{{{LogLevel::trace, "trace"},
                                                     {LogLevel::debug, "debug"},
                                                     {LogLevel::info, "info"},
                                                     {LogLevel::warn, "warn"},
                                                     {LogLevel::error, "error"}}};
constexpr std::array<Named<MotionModel>, 3> kMotionModels{
    {{MotionModel::free, "free"}, {MotionModel::bounded, "bounded"}, {MotionModel::automatic, "auto"}}};
constexpr std::array<Named<PublisherWake>, 2> kPublisherWakes{
    {{PublisherWake::paced, "paced"}, {PublisherWake::every_cycle, "every_cycle"}}};
constexpr std::array<Named<hal::sim::MotionKind>, 6> kMotionKinds{{{hal::sim::MotionKind::rest, "rest"},
                                                                   {hal::sim::MotionKind::rotation, "rotation"},
                                                                   {hal::sim::MotionKind::translation, "translation"},
                                                                   {hal::sim::MotionKind::combined, "combined"},
                                                                   {hal::sim::MotionKind::tumble, "tumble"},
                                                                   {hal::sim::MotionKind::spin, "spin"}}};
constexpr std::array<Named<hal::sim::FaultKind>, 10> kFaultKinds{
    {{hal::sim::FaultKind::disconnect, "disconnect"},
     {hal::sim::FaultKind::stuck, "stuck"},
     {hal::sim::FaultKind::spikes, "spikes"},
     {hal::sim::FaultKind::bias_step, "bias_step"},
     {hal::sim::FaultKind::saturation, "saturation"},
     {hal::sim::FaultKind::bus_errors, "bus_errors"},
     {hal::sim::FaultKind::mag_disturbance, "mag_disturbance"},
     {hal::sim::FaultKind::mux_hang, "mux_hang"},
     {hal::sim::FaultKind::stall, "stall"},
     {hal::sim::FaultKind::clock_step, "clock_step"}}};

constexpr std::array<int, 2> kBusSpeeds{100000, 400000};
constexpr std::array<int, 2> kSensorAddresses{0x68, 0x69};
constexpr std::array<int, 4> kGyroRanges{250, 500, 1000, 2000};
constexpr std::array<int, 4> kAccelRanges{2, 4, 8, 16};
constexpr std::array<int, 7> kDlpfBandwidths{5, 10, 20, 41, 92, 184, 250};
// Thesis board channels first, then the free ones, so defaults are unique for up to 8.
constexpr std::array<int, 8> kDefaultMuxChannels{2, 4, 5, 7, 0, 1, 3, 6};

constexpr std::size_t kMaxFaults = 64;
constexpr std::size_t kMaxSocketPathBytes = 107;  // sizeof(sockaddr_un::sun_path) - 1

template <class E, std::size_t N>
const char* name_of(E value, const std::array<Named<E>, N>& names) {
  for (const auto& n : names)
    if (n.value == value) return n.name;
  return "?";
}

// ---- text helpers ------------------------------------------------------------------------------

std::string join_path(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

// The simulation's "never" (FaultSpec::end_s default); written as .inf and read back as this.
constexpr double kNever_s = 1e300;

// Shortest text that reads back as exactly x; fixed notation unless the number is extreme.
std::string format_real(double x) {
  if (std::isnan(x)) return ".nan";
  if (std::isinf(x) || std::fabs(x) >= kNever_s) return x > 0 ? ".inf" : "-.inf";
  if (x == 0.0) return "0";  // also -0
  char buf[400];
  const double mag = std::fabs(x);
  const auto fmt = (mag >= 1e-5 && mag < 1e15) ? std::chars_format::fixed : std::chars_format::scientific;
  const auto r = std::to_chars(buf, buf + sizeof buf, x, fmt);
  return std::string(buf, r.ptr);
}

std::string format_int(long long x, IntStyle style) {
  char buf[40];
  switch (style) {
    case IntStyle::hex: {
      const auto r = std::to_chars(buf, buf + sizeof buf, x, 16);
      std::string digits(buf, r.ptr);
      if (digits[0] == '-') return "-0x" + digits.substr(1);
      if (digits.size() < 2) digits.insert(0, "0");
      return "0x" + digits;
    }
    case IntStyle::octal: {
      const auto r = std::to_chars(buf, buf + sizeof buf, x, 8);
      std::string digits(buf, r.ptr);
      return digits == "0" ? digits : "0" + digits;
    }
    case IntStyle::decimal: break;
  }
  return std::to_string(x);
}

std::string format_triple(const std::array<double, 3>& v) {
  return "[" + format_real(v[0]) + ", " + format_real(v[1]) + ", " + format_real(v[2]) + "]";
}

// A list of names as a YAML flow sequence: [status, version].
std::string format_names(const std::vector<std::string>& names) {
  std::string out = "[";
  for (std::size_t i = 0; i < names.size(); ++i) out += (i ? ", " : "") + names[i];
  return out + "]";
}

std::string allowed_names_of(const std::vector<std::string>& names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) out += (i ? ", " : "") + names[i];
  return out;
}

// Why a list of names is not acceptable (an unknown or repeated name), or nullopt.
std::optional<std::string> check_names(const std::vector<std::string>& xs, const std::vector<std::string>& allowed,
                                       std::size_t* bad_index) {
  for (std::size_t i = 0; i < xs.size(); ++i) {
    *bad_index = i;
    if (std::find(allowed.begin(), allowed.end(), xs[i]) == allowed.end())
      return "'" + xs[i] + "' is not allowed; allowed values: " + allowed_names_of(allowed);
    for (std::size_t j = 0; j < i; ++j)
      if (xs[j] == xs[i]) return "'" + xs[i] + "' is listed twice (first at [" + std::to_string(j) + "])";
  }
  return std::nullopt;
}

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

// Text as a YAML scalar: plain when that reads back as the same text, else double-quoted.
std::string format_text(const std::string& s) {
  static constexpr std::array<std::string_view, 11> kSpecial{"true", "false", "yes", "no", "on", "off",
                                                             "null", "y", "n", "~", ""};
  bool plain = !s.empty() && (std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_' || s[0] == '/');
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/' || c == '.' || c == '-')) plain = false;
  for (auto w : kSpecial)
    if (iequals(s, w)) plain = false;
  if (plain) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", static_cast<unsigned>(static_cast<unsigned char>(c)));
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string with_unit(const std::string& text, const char* unit) {
  return (unit && *unit) ? text + " " + unit : text;
}

std::string allowed_real(const RealLimits& lim) {
  const bool no_min = lim.min <= -std::numeric_limits<double>::max();
  const bool no_max = lim.max >= std::numeric_limits<double>::max();
  std::string s;
  if (no_min && no_max) {
    s = "any number";
  } else if (no_max) {
    s = (lim.min_open ? "> " : ">= ") + format_real(lim.min);
  } else if (lim.min_open) {
    s = "> " + format_real(lim.min) + " and <= " + format_real(lim.max);
  } else {
    s = format_real(lim.min) + " to " + format_real(lim.max);
  }
  if (lim.allow_infinity) s += ", or .inf";
  return s;
}

std::string allowed_int(const IntLimits& lim, IntStyle style) {
  return format_int(lim.min, style) + " to " + format_int(lim.max, style);
}

std::string allowed_choice(std::span<const int> values, IntStyle style) {
  std::string s;
  for (std::size_t i = 0; i < values.size(); ++i) s += (i ? ", " : "") + format_int(values[i], style);
  return s;
}

template <class E, std::size_t N>
std::string allowed_names(const std::array<Named<E>, N>& names) {
  std::string s;
  for (std::size_t i = 0; i < N; ++i) s += (i ? ", " : "") + std::string(names[i].name);
  return s;
}

std::string allowed_text(TextRule rule) {
  switch (rule) {
    case TextRule::any: return "any text";
    case TextRule::nonempty: return "non-empty text";
    case TextRule::name: return "1 to 32 characters from A-Z a-z 0-9 _ -";
    case TextRule::no_space: return "non-empty text without spaces";
    case TextRule::topic_prefix: return "A-Z a-z 0-9 _ / (not starting with /), may be empty";
    case TextRule::socket_path: return "a path of 1 to 107 bytes";
    case TextRule::group: return "a group name, or empty";
    case TextRule::path: return "a path (relative = to the config file's directory), or empty";
  }
  return "text";
}

std::optional<std::string> check_real(double x, const RealLimits& lim, const char* unit) {
  if (std::isnan(x)) return "is not a number (NaN); allowed: " + with_unit(allowed_real(lim), unit);
  if (std::isinf(x) && !(lim.allow_infinity && x > 0))
    return format_real(x) + " is not allowed; allowed: " + with_unit(allowed_real(lim), unit);
  if (std::isinf(x)) return std::nullopt;
  const bool low = lim.min_open ? !(x > lim.min) : x < lim.min;
  if (low || x > lim.max)
    return format_real(x) + " is out of range; allowed: " + with_unit(allowed_real(lim), unit);
  return std::nullopt;
}

std::optional<std::string> check_int(long long x, const IntLimits& lim, IntStyle style, const char* unit) {
  if (x < lim.min || x > lim.max)
    return format_int(x, style) + " is out of range; allowed: " + with_unit(allowed_int(lim, style), unit);
  return std::nullopt;
}

std::optional<std::string> check_choice(int x, std::span<const int> values, IntStyle style, const char* unit) {
  if (std::find(values.begin(), values.end(), x) != values.end()) return std::nullopt;
  return format_int(x, style) + " is not allowed; allowed values: " + with_unit(allowed_choice(values, style), unit);
}

std::optional<std::string> check_text(const std::string& s, TextRule rule) {
  const auto bad = [&](const std::string& why) {
    return std::optional<std::string>(why + "; allowed: " + allowed_text(rule));
  };
  const auto has_space = [&] {
    return std::any_of(s.begin(), s.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; });
  };
  switch (rule) {
    case TextRule::any:
    case TextRule::path: return std::nullopt;  // existence is checked when it is needed (check_security)
    case TextRule::nonempty:
      if (s.empty()) return bad("must not be empty");
      return std::nullopt;
    case TextRule::name:
      if (s.empty() || s.size() > 32) return bad("'" + s + "' has " + std::to_string(s.size()) + " characters");
      for (char c : s)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'))
          return bad("'" + s + "' contains '" + std::string(1, c) + "'");
      return std::nullopt;
    case TextRule::no_space:
      if (s.empty()) return bad("must not be empty");
      if (has_space()) return bad("'" + s + "' contains a space");
      return std::nullopt;
    case TextRule::topic_prefix:
      if (!s.empty() && s[0] == '/') return bad("'" + s + "' starts with /");
      for (char c : s)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/'))
          return bad("'" + s + "' contains '" + std::string(1, c) + "'");
      return std::nullopt;
    case TextRule::socket_path:
      if (s.empty() || s.size() > kMaxSocketPathBytes)
        return bad("'" + s + "' is " + std::to_string(s.size()) + " bytes long");
      return std::nullopt;
    case TextRule::group:
      if (has_space() || s.find(':') != std::string::npos) return bad("'" + s + "' is not a group name");
      return std::nullopt;
  }
  return std::nullopt;
}

// Levenshtein distance, case-insensitive, for "did you mean".
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) ==
                        std::tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (same ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

// The closest known key, if close enough to be a plausible typo or a truncation.
std::optional<std::string> closest_key(const std::string& unknown, const std::vector<std::string>& known) {
  std::optional<std::string> best;
  std::size_t best_distance = std::numeric_limits<std::size_t>::max();
  for (const auto& k : known) {
    std::size_t d = edit_distance(unknown, k);
    const std::size_t limit = std::max<std::size_t>(2, k.size() / 3);
    const bool prefix = unknown.size() >= 3 && (k.rfind(unknown, 0) == 0 || unknown.rfind(k, 0) == 0);
    if (d > limit && !prefix) continue;
    if (prefix) d = std::min(d, limit);
    if (d < best_distance) {
      best_distance = d;
      best = k;
    }
  }
  return best;
}

// ---- parsing of scalars ---------------------------------------------------------------------------

std::optional<double> parse_real(std::string_view s) {
  if (s.empty()) return std::nullopt;
  bool negative = false;
  if (s[0] == '+' || s[0] == '-') {
    negative = s[0] == '-';
    s.remove_prefix(1);
  }
  if (s == ".inf" || s == ".Inf" || s == ".INF")
    return negative ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
  if (s.empty() || s[0] == '+' || s[0] == '-') return std::nullopt;
  double x = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), x, std::chars_format::general);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  if (std::isnan(x) || std::isinf(x)) return std::nullopt;  // "nan"/"inf" spelled C-style, or overflow
  return negative ? -x : x;
}

// Integers: decimal, 0x hex, 0o octal, 0b binary; with IntStyle::octal bare digits are octal
// (a file mode written 0660 or 660 means what chmod means).
std::optional<long long> parse_integer(std::string_view s, IntStyle style) {
  if (s.empty()) return std::nullopt;
  bool negative = false;
  if (s[0] == '+' || s[0] == '-') {
    negative = s[0] == '-';
    s.remove_prefix(1);
  }
  int base = style == IntStyle::octal ? 8 : 10;
  if (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
    base = 16;
    s.remove_prefix(2);
  } else if (s.size() > 2 && s[0] == '0' && (s[1] == 'o' || s[1] == 'O')) {
    base = 8;
    s.remove_prefix(2);
  } else if (s.size() > 2 && s[0] == '0' && (s[1] == 'b' || s[1] == 'B')) {
    base = 2;
    s.remove_prefix(2);
  }
  if (s.empty() || s[0] == '+' || s[0] == '-') return std::nullopt;
  unsigned long long magnitude = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), magnitude, base);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  constexpr auto kMax = static_cast<unsigned long long>(std::numeric_limits<long long>::max());
  if (magnitude > kMax) return std::nullopt;
  const auto v = static_cast<long long>(magnitude);
  return negative ? -v : v;
}

std::optional<bool> parse_bool(std::string_view s) {
  for (auto w : {"true", "yes", "on"})
    if (iequals(s, w)) return true;
  for (auto w : {"false", "no", "off"})
    if (iequals(s, w)) return false;
  return std::nullopt;
}

// ---- locations -------------------------------------------------------------------------------------

struct Loc {
  int line = 0;    // 1-based; 0 = unknown
  int column = 0;  // 1-based; 0 = unknown
};

Loc loc_of(const YAML::Mark& m) {
  if (m.is_null() || m.line < 0) return {};
  return {m.line + 1, m.column + 1};
}

using LocationTable = std::map<std::string, Loc>;

// Turns a key path into a ConfigError at the best known location: the key itself, or the
// nearest enclosing key that has one.
class Locator {
 public:
  Locator(std::string source, const LocationTable* table) : source_(std::move(source)), table_(table) {}

  [[noreturn]] void fail(const std::string& path, const std::string& detail) const {
    const Loc loc = find(path);
    throw ConfigError(source_, loc.line, loc.column, path, detail);
  }

 private:
  Loc find(std::string path) const {
    if (!table_) return {};
    while (true) {
      if (const auto it = table_->find(path); it != table_->end() && it->second.line > 0) return it->second;
      const auto cut = path.find_last_of(".[");
      if (cut == std::string::npos || cut == 0) break;
      path.resize(cut);
    }
    return {1, 0};
  }

  std::string source_;
  const LocationTable* table_;
};

std::string kind_of(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Null: return "nothing (null)";
    case YAML::NodeType::Scalar: return "'" + n.Scalar() + "'";
    case YAML::NodeType::Sequence: return "a list";
    case YAML::NodeType::Map: return "a mapping";
    case YAML::NodeType::Undefined: break;
  }
  return "nothing";
}

// Every dotted key path that exists somewhere in the schema (list indices as []), to point a
// key written in the wrong section at the right one.
const std::vector<std::string>& schema_key_paths();

// ---- Reader ------------------------------------------------------------------------------------

class Reader {
 public:
  static constexpr bool kParsing = true;

  Reader(std::string source, LocationTable& locs) : source_(std::move(source)), locs_(locs) {}

  void begin_root(const YAML::Node& root) {
    Frame f;
    f.loc = loc_of(root.Mark());
    if (f.loc.line == 0) f.loc = {1, 0};
    if (root.IsMap()) {
      f.entries = entries_of(root, "");
    } else if (!root.IsNull()) {
      fail("", f.loc,
           "expected a mapping of sections (board, fusion, sampler, dds, control, storage, logging, sim), got " +
               kind_of(root));
    }
    frames_.push_back(std::move(f));
  }
  void end_root() { finish_frame(); }

  void real(const Key& k, double& x, const RealLimits&) {
    if (Entry* e = take(k)) x = real_value(*e, k);
  }

  template <class T>
  void integer(const Key& k, T& x, const IntLimits& lim, IntStyle style) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const std::string expected = "an integer (" + allowed_int(lim, style) + ")";
    const std::string s = scalar_text(*e, path, expected, false);
    const auto v = parse_integer(s, style);
    if (!v) fail(path, value_loc(*e), "expected " + expected + ", got '" + s + "'");
    constexpr long long lo = std::is_unsigned_v<T> ? 0 : static_cast<long long>(std::numeric_limits<T>::min());
    constexpr long long hi = sizeof(T) >= sizeof(long long) ? std::numeric_limits<long long>::max()
                                                            : static_cast<long long>(std::numeric_limits<T>::max());
    if (*v < lo || *v > hi)
      fail(path, value_loc(*e), s + " is out of range; allowed: " + with_unit(allowed_int(lim, style), k.unit));
    x = static_cast<T>(*v);
  }

  void int_choice(const Key& k, int& x, std::span<const int> values, IntStyle style) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const std::string expected = "one of " + with_unit(allowed_choice(values, style), k.unit);
    const std::string s = scalar_text(*e, path, expected, false);
    const auto v = parse_integer(s, style);
    if (!v || *v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max())
      fail(path, value_loc(*e), "expected " + expected + ", got '" + s + "'");
    x = static_cast<int>(*v);
  }

  void boolean(const Key& k, bool& x) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const std::string s = scalar_text(*e, path, "true or false", false);
    const auto v = parse_bool(s);
    if (!v) fail(path, value_loc(*e), "expected true or false, got '" + s + "'");
    x = *v;
  }

  void text(const Key& k, std::string& x, TextRule) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    if (e->value.IsNull()) {
      x.clear();  // `key:` with nothing: the empty text
      return;
    }
    x = scalar_text(*e, path, "text", true);
  }

  template <class E, std::size_t N>
  void choice(const Key& k, E& x, const std::array<Named<E>, N>& names) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const std::string s = scalar_text(*e, path, "one of " + allowed_names(names), true);
    for (const auto& n : names) {
      if (s == n.name) {
        x = n.value;
        return;
      }
    }
    fail(path, value_loc(*e), "'" + s + "' is not allowed; allowed values: " + allowed_names(names));
  }

  void triple(const Key& k, std::array<double, 3>& x, const RealLimits&, const char* labels) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const std::string expected = std::string("a list of 3 numbers ") + labels + unit_note(k.unit);
    if (!e->value.IsSequence()) fail(path, e->key_loc, "expected " + expected + ", got " + kind_of(e->value));
    if (e->value.size() != 3)
      fail(path, e->key_loc, "expected " + expected + ", got " + std::to_string(e->value.size()) +
                                 (e->value.size() == 1 ? " element" : " elements"));
    std::array<double, 3> v{};
    for (std::size_t i = 0; i < 3; ++i) {
      const YAML::Node item = e->value[i];
      const std::string item_path = path + "[" + std::to_string(i) + "]";
      Loc loc = loc_of(item.Mark());
      if (loc.line == 0) loc = e->key_loc;
      locs_[item_path] = loc;
      std::optional<double> parsed;
      if (item.IsScalar() && item.Tag() != "!") parsed = parse_real(item.Scalar());
      if (!parsed) fail(item_path, loc, "expected a number" + unit_note(k.unit) + ", got " + kind_of(item));
      v[i] = *parsed;
    }
    x = v;
  }
  void triple(const Key& k, fusion::Vec3& x, const RealLimits& lim, const char* labels) {
    std::array<double, 3> a{x.x(), x.y(), x.z()};
    triple(k, a, lim, labels);
    x = fusion::Vec3(a[0], a[1], a[2]);
  }

  void optional_real(const Key& k, std::optional<double>& x, const RealLimits&) {
    Entry* e = take(k);
    if (!e) return;
    if (e->value.IsNull()) x.reset();  // null = not overridden
    else x = real_value(*e, k);
  }

  void names(const Key& k, std::vector<std::string>& xs, const std::vector<std::string>& allowed) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    std::vector<std::string> out;
    if (!e->value.IsNull()) {  // `key:` with nothing: the empty list
      if (!e->value.IsSequence())
        fail(path, value_loc(*e), "expected a list of names (" + allowed_names_of(allowed) + "), got " +
                                      kind_of(e->value));
      for (std::size_t i = 0; i < e->value.size(); ++i) {
        const YAML::Node item = e->value[i];
        const std::string item_path = path + "[" + std::to_string(i) + "]";
        Loc loc = loc_of(item.Mark());
        if (loc.line == 0) loc = e->key_loc;
        locs_[item_path] = loc;
        if (!item.IsScalar()) fail(item_path, loc, "expected a name, got " + kind_of(item));
        out.push_back(item.Scalar());
        std::size_t bad = 0;
        if (auto err = check_names(out, allowed, &bad)) fail(item_path, loc, *err);
      }
    }
    xs = std::move(out);
  }

  template <class F>
  void section(const Key& k, F&& children) {
    Entry* e = take(k);
    Frame f;
    f.path = child(k.name);
    f.loc = e ? e->key_loc : frames_.back().loc;
    if (e && !e->value.IsNull()) {
      if (!e->value.IsMap())
        fail(f.path, e->key_loc, "expected a section (a mapping of keys), got " + kind_of(e->value));
      f.entries = entries_of(e->value, f.path);
    }
    frames_.push_back(std::move(f));
    children();
    finish_frame();
  }

  template <class T, class MakeDefault, class Element>
  void list(const Key& k, std::vector<T>& xs, std::size_t, std::size_t, MakeDefault&& make, Element&& element) {
    Entry* e = take(k);
    if (!e) return;
    const std::string path = child(k.name);
    const Loc key_loc = e->key_loc;
    const YAML::Node seq = e->value;
    std::vector<T> out;
    if (!seq.IsNull()) {
      if (!seq.IsSequence()) fail(path, key_loc, "expected a list, got " + kind_of(seq));
      for (std::size_t i = 0; i < seq.size(); ++i) {
        const YAML::Node item = seq[i];
        Frame f;
        f.path = path + "[" + std::to_string(i) + "]";
        f.loc = loc_of(item.Mark());
        if (f.loc.line == 0) f.loc = key_loc;
        locs_[f.path] = f.loc;
        if (!item.IsMap()) fail(f.path, f.loc, "expected a mapping (the keys of one entry), got " + kind_of(item));
        f.entries = entries_of(item, f.path);
        frames_.push_back(std::move(f));
        T value = make(i);
        element(value, i);
        finish_frame();
        out.push_back(std::move(value));
      }
    }
    xs = std::move(out);
  }

 private:
  struct Entry {
    std::string key;
    Loc key_loc;
    YAML::Node value;
    bool used = false;
  };
  struct Frame {
    std::string path;
    Loc loc;
    std::vector<Entry> entries;
    std::vector<std::string> known;
  };

  [[noreturn]] void fail(const std::string& path, Loc loc, const std::string& detail) const {
    throw ConfigError(source_, loc.line, loc.column, path, detail);
  }

  double real_value(const Entry& e, const Key& k) const {
    const std::string path = child(k.name);
    const std::string s = scalar_text(e, path, "a number" + unit_note(k.unit), false);
    const auto v = parse_real(s);
    if (!v) fail(path, value_loc(e), "expected a number" + unit_note(k.unit) + ", got '" + s + "'");
    return *v;
  }

  static std::string unit_note(const char* unit) { return (unit && *unit) ? std::string(" (") + unit + ")" : ""; }

  std::string child(const char* key) const { return join_path(frames_.back().path, key); }

  static Loc value_loc(const Entry& e) {
    if (e.value.IsScalar()) {
      const Loc l = loc_of(e.value.Mark());
      if (l.line > 0) return l;
    }
    return e.key_loc;
  }

  std::vector<Entry> entries_of(const YAML::Node& map, const std::string& path) const {
    std::vector<Entry> entries;
    for (auto it = map.begin(); it != map.end(); ++it) {
      const Loc kl = loc_of(it->first.Mark());
      if (!it->first.IsScalar()) fail(path, kl, "a key must be a plain name, got " + kind_of(it->first));
      const std::string key = it->first.Scalar();
      for (const Entry& prev : entries)
        if (prev.key == key)
          fail(join_path(path, key), kl,
               "duplicate key; first given at line " + std::to_string(prev.key_loc.line));
      entries.push_back({key, kl, it->second, false});
    }
    return entries;
  }

  Entry* take(const Key& k) {
    Frame& f = frames_.back();
    f.known.emplace_back(k.name);
    const std::string path = join_path(f.path, k.name);
    for (Entry& e : f.entries) {
      if (e.key == k.name) {
        e.used = true;
        locs_[path] = value_loc(e);
        return &e;
      }
    }
    locs_[path] = f.loc;
    if (k.required) fail(path, f.loc, "required key is missing");
    return nullptr;
  }

  // The scalar of an entry, or an error naming what was expected instead.
  std::string scalar_text(const Entry& e, const std::string& path, const std::string& expected,
                          bool quoted_ok) const {
    if (!e.value.IsScalar()) fail(path, value_loc(e), "expected " + expected + ", got " + kind_of(e.value));
    if (!quoted_ok && e.value.Tag() == "!")
      fail(path, value_loc(e), "expected " + expected + ", got the quoted text \"" + e.value.Scalar() + "\"");
    return e.value.Scalar();
  }

  void finish_frame() {
    const Frame& f = frames_.back();
    for (const Entry& e : f.entries) {
      if (e.used) continue;
      std::string detail = "unknown key";
      if (const auto near = closest_key(e.key, f.known)) {
        detail += "; did you mean '" + *near + "'?";
      } else {
        // Written in the wrong section? Point at where it belongs.
        std::string here = f.path;
        for (std::size_t i = 0; (i = here.find('[', i)) != std::string::npos; i += 2)
          here.replace(i, here.find(']', i) - i + 1, "[]");
        std::vector<std::string> elsewhere;
        for (const auto& p : schema_key_paths()) {
          const auto dot = p.find_last_of('.');
          std::string last = dot == std::string::npos ? p : p.substr(dot + 1);
          if (last.size() > 2 && last.compare(last.size() - 2, 2, "[]") == 0) last.resize(last.size() - 2);
          const std::string parent = dot == std::string::npos ? "" : p.substr(0, dot);
          if (last == e.key && parent != here) elsewhere.push_back("'" + p + "'");
        }
        if (elsewhere.size() == 1) detail += "; did you mean " + elsewhere[0] + "?";
        else if (elsewhere.size() == 2) detail += "; did you mean " + elsewhere[0] + " or " + elsewhere[1] + "?";
      }
      std::string known;
      for (std::size_t i = 0; i < f.known.size(); ++i) known += (i ? ", " : "") + f.known[i];
      detail += f.path.empty() ? " (allowed sections: " + known + ")" : " (allowed keys here: " + known + ")";
      fail(join_path(f.path, e.key), e.key_loc, detail);
    }
    frames_.pop_back();
  }

  std::string source_;
  LocationTable& locs_;
  std::vector<Frame> frames_;
};

// ---- Checker -----------------------------------------------------------------------------------

class Checker {
 public:
  static constexpr bool kParsing = false;

  explicit Checker(const Locator& at) : at_(at) { paths_.emplace_back(); }

  void real(const Key& k, const double& x, const RealLimits& lim) {
    if (auto err = check_real(x, lim, k.unit)) at_.fail(child(k.name), *err);
  }
  template <class T>
  void integer(const Key& k, const T& x, const IntLimits& lim, IntStyle style) {
    if constexpr (std::is_unsigned_v<T>) {
      if (x > static_cast<unsigned long long>(std::numeric_limits<long long>::max()))
        at_.fail(child(k.name), "is out of range; allowed: " + allowed_int(lim, style));
    }
    if (auto err = check_int(static_cast<long long>(x), lim, style, k.unit)) at_.fail(child(k.name), *err);
  }
  void int_choice(const Key& k, const int& x, std::span<const int> values, IntStyle style) {
    if (auto err = check_choice(x, values, style, k.unit)) at_.fail(child(k.name), *err);
  }
  void boolean(const Key&, const bool&) {}
  void text(const Key& k, const std::string& x, TextRule rule) {
    if (auto err = check_text(x, rule)) at_.fail(child(k.name), *err);
  }
  template <class E, std::size_t N>
  void choice(const Key& k, const E& x, const std::array<Named<E>, N>& names) {
    for (const auto& n : names)
      if (n.value == x) return;
    at_.fail(child(k.name), "is not one of the allowed values: " + allowed_names(names));
  }
  void triple(const Key& k, const std::array<double, 3>& x, const RealLimits& lim, const char*) {
    for (std::size_t i = 0; i < 3; ++i)
      if (auto err = check_real(x[i], lim, k.unit))
        at_.fail(child(k.name) + "[" + std::to_string(i) + "]", *err);
  }
  void triple(const Key& k, const fusion::Vec3& x, const RealLimits& lim, const char* labels) {
    triple(k, std::array<double, 3>{x.x(), x.y(), x.z()}, lim, labels);
  }
  void optional_real(const Key& k, const std::optional<double>& x, const RealLimits& lim) {
    if (x) real(k, *x, lim);
  }
  void names(const Key& k, const std::vector<std::string>& xs, const std::vector<std::string>& allowed) {
    std::size_t bad = 0;
    if (auto err = check_names(xs, allowed, &bad)) at_.fail(child(k.name) + "[" + std::to_string(bad) + "]", *err);
  }
  template <class F>
  void section(const Key& k, F&& children) {
    paths_.push_back(child(k.name));
    children();
    paths_.pop_back();
  }
  template <class T, class MakeDefault, class Element>
  void list(const Key& k, std::vector<T>& xs, std::size_t min, std::size_t max, MakeDefault&&, Element&& element) {
    const std::string path = child(k.name);
    if (xs.size() < min || xs.size() > max)
      at_.fail(path, "has " + std::to_string(xs.size()) + (xs.size() == 1 ? " entry" : " entries") +
                         "; allowed: " + std::to_string(min) + " to " + std::to_string(max) + " entries");
    for (std::size_t i = 0; i < xs.size(); ++i) {
      paths_.push_back(path + "[" + std::to_string(i) + "]");
      element(xs[i], i);
      paths_.pop_back();
    }
  }

 private:
  std::string child(const char* key) const { return join_path(paths_.back(), key); }
  const Locator& at_;
  std::vector<std::string> paths_;
};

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

// ---- Emitter -----------------------------------------------------------------------------------

// What a key's comment says besides its meaning: unit, default, allowed values.
struct Facts {
  std::string type;
  std::string allowed;
};

Facts facts_real(const RealLimits& lim) { return {lim.allow_infinity ? "number or .inf" : "number", allowed_real(lim)}; }
Facts facts_int(const IntLimits& lim, IntStyle style) {
  return {style == IntStyle::octal ? "octal integer" : style == IntStyle::hex ? "integer (hex)" : "integer",
          allowed_int(lim, style)};
}
Facts facts_choice(std::span<const int> values, IntStyle style) {
  return {style == IntStyle::hex ? "integer (hex)" : "integer", allowed_choice(values, style)};
}

std::vector<std::string> wrap(const std::string& text, std::size_t width) {
  std::vector<std::string> lines;
  std::istringstream words(text);
  std::string word, line;
  while (words >> word) {
    if (!line.empty() && line.size() + 1 + word.size() > width) {
      lines.push_back(line);
      line.clear();
    }
    line += (line.empty() ? "" : " ") + word;
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

class Emitter {
 public:
  static constexpr bool kParsing = false;

  // comments: write each key's documentation; values_are_defaults: the values written are the
  // defaults, so the comments may say "Default: <value>".
  Emitter(bool comments, bool values_are_defaults) : comments_(comments), defaults_(values_are_defaults) {}
  std::string out;

  void real(const Key& k, const double& x, const RealLimits& lim) { scalar(k, format_real(x), facts_real(lim)); }
  template <class T>
  void integer(const Key& k, const T& x, const IntLimits& lim, IntStyle style) {
    std::string v = format_int(static_cast<long long>(x), style);
    if constexpr (std::is_unsigned_v<T>) v = std::to_string(x);
    scalar(k, v, facts_int(lim, style));
  }
  void int_choice(const Key& k, const int& x, std::span<const int> values, IntStyle style) {
    scalar(k, format_int(x, style), facts_choice(values, style));
  }
  void boolean(const Key& k, const bool& x) { scalar(k, x ? "true" : "false", {"boolean", "true, false"}); }
  void text(const Key& k, const std::string& x, TextRule rule) { scalar(k, format_text(x), {"text", allowed_text(rule)}); }
  template <class E, std::size_t N>
  void choice(const Key& k, const E& x, const std::array<Named<E>, N>& names) {
    scalar(k, name_of(x, names), {"enum", allowed_names(names)});
  }
  void triple(const Key& k, const std::array<double, 3>& x, const RealLimits& lim, const char* labels) {
    scalar(k, format_triple(x), {std::string("list of 3 numbers ") + labels, "each " + allowed_real(lim)});
  }
  void triple(const Key& k, const fusion::Vec3& x, const RealLimits& lim, const char* labels) {
    triple(k, std::array<double, 3>{x.x(), x.y(), x.z()}, lim, labels);
  }
  void optional_real(const Key& k, const std::optional<double>& x, const RealLimits& lim) {
    scalar(k, x ? format_real(*x) : "null", {"number or null", allowed_real(lim) + ", or null"});
  }
  void names(const Key& k, const std::vector<std::string>& xs, const std::vector<std::string>& allowed) {
    scalar(k, format_names(xs), {"list of names", "any of " + allowed_names_of(allowed)});
  }
  template <class F>
  void section(const Key& k, F&& children) {
    if (comments_ && indent_ == 0 && !out.empty()) out += "\n";  // air between top-level sections
    comment(k, nullptr, "");
    line(std::string(k.name) + ":");
    indent_ += 2;
    children();
    indent_ -= 2;
  }
  template <class T, class MakeDefault, class Element>
  void list(const Key& k, std::vector<T>& xs, std::size_t min, std::size_t max, MakeDefault&& make, Element&& element) {
    const Facts facts{"list", std::to_string(min) + " to " + std::to_string(max) + " entries"};
    comment(k, &facts, "");
    if (xs.empty()) {
      if (comments_ && quiet_ == 0 && comment_base_ < 0) {
        // Document an entry's keys as a commented-out example entry.
        write_comment_lines({"Each entry (keys shown with their defaults):"});
        T example = make(0);
        comment_base_ = indent_;
        indent_ += 4;
        dash_pending_ = true;
        element(example, std::size_t{0});
        dash_pending_ = false;
        indent_ -= 4;
        comment_base_ = -1;
      }
      line(std::string(k.name) + ": []");
      return;
    }
    line(std::string(k.name) + ":");
    indent_ += 4;
    for (std::size_t i = 0; i < xs.size(); ++i) {
      dash_pending_ = true;
      if (i > 0) ++quiet_;  // document the first entry only
      element(xs[i], i);
      if (i > 0) --quiet_;
    }
    indent_ -= 4;
  }

 private:
  void scalar(const Key& k, const std::string& value, const Facts& facts) {
    comment(k, &facts, value);
    line(std::string(k.name) + ": " + value);
  }

  // Column of the next line's text: a list entry's first key shares its line with the dash,
  // and comments before it sit at the dash's column.
  int column() const { return dash_pending_ ? indent_ - 2 : indent_; }

  std::string lead(int col) const {
    if (comment_base_ < 0) return std::string(static_cast<std::size_t>(col), ' ');
    return std::string(static_cast<std::size_t>(comment_base_), ' ') + "# " +
           std::string(static_cast<std::size_t>(col - comment_base_), ' ');
  }

  void line(const std::string& text) {
    out += lead(column()) + (dash_pending_ ? "- " : "") + text + "\n";
    dash_pending_ = false;
  }

  void write_comment_lines(const std::vector<std::string>& lines) {
    for (const auto& l : lines) out += lead(column()) + "# " + l + "\n";
  }

  void comment(const Key& k, const Facts* facts, const std::string& value) {
    if (!comments_ || quiet_ > 0) return;
    std::string text = k.doc;
    if (facts) {
      if (k.unit && *k.unit) text += " Unit: " + std::string(k.unit) + ".";
      if (k.required) text += " Required.";
      else if (defaults_ && !value.empty()) text += " Default: " + value + ".";
      text += " Allowed: " + facts->allowed + ".";
    }
    const int used = column() + 2 + (comment_base_ < 0 ? 0 : 2);
    write_comment_lines(wrap(text, static_cast<std::size_t>(std::max(40, 98 - used))));
  }

  bool comments_;
  bool defaults_;
  int indent_ = 0;
  int quiet_ = 0;
  int comment_base_ = -1;  // >= 0: writing a commented-out block, "# " at this column
  bool dash_pending_ = false;
};

// ---- DocWriter ---------------------------------------------------------------------------------

std::string md_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|') out += "\\|";
    else out += c;
  }
  return out;
}

class DocWriter {
 public:
  static constexpr bool kParsing = false;

  DocWriter() { open(""); }

  std::string markdown() const {
    std::string out;
    for (const auto& [path, rows] : tables_) {
      out += "### " + (path.empty() ? std::string("Top level") : "`" + path + "`") + "\n\n";
      out += "| Key | Type | Unit | Default | Allowed | Meaning |\n|---|---|---|---|---|---|\n";
      for (const auto& r : rows) out += r + "\n";
      out += "\n";
    }
    return out;
  }

  void real(const Key& k, const double& x, const RealLimits& lim) { row(k, format_real(x), facts_real(lim)); }
  template <class T>
  void integer(const Key& k, const T& x, const IntLimits& lim, IntStyle style) {
    std::string v = format_int(static_cast<long long>(x), style);
    if constexpr (std::is_unsigned_v<T>) v = std::to_string(x);
    row(k, v, facts_int(lim, style));
  }
  void int_choice(const Key& k, const int& x, std::span<const int> values, IntStyle style) {
    row(k, format_int(x, style), facts_choice(values, style));
  }
  void boolean(const Key& k, const bool& x) { row(k, x ? "true" : "false", {"boolean", "true, false"}); }
  void text(const Key& k, const std::string& x, TextRule rule) {
    row(k, x.empty() ? "\"\"" : format_text(x), {"text", allowed_text(rule)});
  }
  template <class E, std::size_t N>
  void choice(const Key& k, const E& x, const std::array<Named<E>, N>& names) {
    row(k, name_of(x, names), {"enum", allowed_names(names)});
  }
  void triple(const Key& k, const std::array<double, 3>& x, const RealLimits& lim, const char* labels) {
    row(k, format_triple(x), {std::string("3 numbers ") + labels, "each " + allowed_real(lim)});
  }
  void triple(const Key& k, const fusion::Vec3& x, const RealLimits& lim, const char* labels) {
    triple(k, std::array<double, 3>{x.x(), x.y(), x.z()}, lim, labels);
  }
  void optional_real(const Key& k, const std::optional<double>& x, const RealLimits& lim) {
    row(k, x ? format_real(*x) : "null", {"number or null", allowed_real(lim) + ", or null"});
  }
  void names(const Key& k, const std::vector<std::string>& xs, const std::vector<std::string>& allowed) {
    row(k, format_names(xs), {"list of names", "any of " + allowed_names_of(allowed)});
  }
  template <class F>
  void section(const Key& k, F&& children) {
    const std::string path = join_path(current_, k.name);
    row(k, "", {"section", ""}, "See `" + path + "`.");
    const std::string saved = current_;
    open(path);
    children();
    current_ = saved;
  }
  template <class T, class MakeDefault, class Element>
  void list(const Key& k, std::vector<T>&, std::size_t min, std::size_t max, MakeDefault&& make, Element&& element) {
    const std::string path = join_path(current_, k.name) + "[]";
    row(k, "", {"list", std::to_string(min) + " to " + std::to_string(max) + " entries"},
        "Entries: see `" + path + "`.");
    const std::string saved = current_;
    open(path);
    T example = make(0);
    element(example, std::size_t{0});
    current_ = saved;
  }

 private:
  void open(const std::string& path) {
    current_ = path;
    for (const auto& t : tables_)
      if (t.first == path) return;
    tables_.push_back({path, {}});
  }
  void row(const Key& k, const std::string& def, const Facts& facts, const std::string& extra = "") {
    std::string meaning = k.doc;
    if (!extra.empty()) meaning += " " + extra;
    const std::string shown_default = k.required ? "required" : def.empty() ? "" : "`" + def + "`";
    std::string r = "| `" + std::string(k.name) + "` | " + md_escape(facts.type) + " | " + md_escape(k.unit) + " | " +
                    md_escape(shown_default) + " | " + md_escape(facts.allowed) + " | " + md_escape(meaning) + " |";
    for (auto& t : tables_)
      if (t.first == current_) t.second.push_back(r);
  }

  std::string current_;
  std::vector<std::pair<std::string, std::vector<std::string>>> tables_;
};

// ---- the schema ---------------------------------------------------------------------------------
// Each describe_* names the keys of one struct, with documentation and limits. The visitor
// decides what happens: read, check, write, flatten or document.

template <class V>
void describe_gpio(V& v, GpioLineConfig& g) {
  v.text({"chip", "", "GPIO chip: a name in /dev (gpiochip0) or a full path."}, g.chip, TextRule::nonempty);
  v.integer({"line", "", "Line offset on the chip; -1 = not connected."}, g.line, IntLimits{-1, 1023},
            IntStyle::decimal);
}

template <class V>
void describe_sensor(V& v, SensorConfig& s) {
  v.text({"name", "", "Name of the sensor in status, logs and health topics; unique on the board.", true}, s.name,
         TextRule::name);
  v.triple({"position_m", "m", "Position of the sensor in the board frame (the lever arm used to combine the "
                               "accelerometers)."},
           s.position_m, closed(-10.0, 10.0), "[x, y, z]");
  v.triple({"rotation_deg", "deg", "Orientation of the sensor's axes in the board frame, [yaw, pitch, roll]: "
                                   "R_board_from_sensor = Rz(yaw)·Ry(pitch)·Rx(roll)."},
           s.rotation_deg, closed(-360.0, 360.0), "[yaw, pitch, roll]");
  v.integer({"mux_channel", "", "Multiplexer channel the sensor is on; unique when the multiplexer is enabled. "
                                "The default depends on the entry's position: 2, 4, 5, 7 (the thesis board), then "
                                "0, 1, 3, 6."},
            s.mux_channel, IntLimits{0, 7}, IntStyle::decimal);
  v.int_choice({"address", "", "7-bit I2C address of the MPU-9250: 0x68 with AD0 low, 0x69 with AD0 high."},
               s.address, kSensorAddresses, IntStyle::hex);
  v.boolean({"magnetometer", "", "Read the AK8963 magnetometer in the MPU-9250; false for a chip without one "
                                 "(MPU-6500) or with a broken one."},
            s.magnetometer);
  v.int_choice({"gyro_range_dps", "deg/s", "Gyroscope full scale (GYRO_FS_SEL). At 2000 fast motion does not clip "
                                           "and the resolution (0.061 deg/s per LSB) is still below the noise."},
               s.gyro_range_dps, kGyroRanges, IntStyle::decimal);
  v.int_choice({"accel_range_g", "g", "Accelerometer full scale (ACCEL_FS_SEL). 8 g leaves headroom for taps and "
                                      "vibration, which clip at 2 or 4 g and then bias the attitude; its resolution "
                                      "(0.24 mg per LSB) is ten times below the noise."},
               s.accel_range_g, kAccelRanges, IntStyle::decimal);
  v.int_choice({"dlpf_hz", "Hz", "Digital low-pass bandwidth of gyroscope and accelerometer (DLPF_CFG and "
                                 "A_DLPF_CFG). Keep it below half of fusion.rate_hz against aliasing: 41 for 100 "
                                 "Hz, 92 for 200 Hz, 184 for 500 Hz. The estimator allows for the filter's "
                                 "group delay (datasheet: 5.9 ms at 41 Hz); the simulated chips have none."},
               s.dlpf_hz, kDlpfBandwidths, IntStyle::decimal);
  v.section({"noise", "", "This sensor's noise figures, replacing the fusion.* datasheet values (e.g. measured "
                          "with imuctl allan); null = use fusion.*."},
            [&] {
              v.optional_real({"gyro_noise_density_dps_rthz", "deg/s/sqrt(Hz)", "Gyroscope white-noise density."},
                              s.noise.gyro_noise_density_dps_rthz, positive(1.0));
              v.optional_real({"accel_noise_density_ug_rthz", "ug/sqrt(Hz)", "Accelerometer white-noise density."},
                              s.noise.accel_noise_density_ug_rthz, positive(10000.0));
              v.optional_real({"mag_noise_uT", "uT", "Magnetometer noise per sample (1 sigma)."}, s.noise.mag_noise_uT,
                              positive(100.0));
            });
}

template <class V>
void describe_board(V& v, BoardConfig& b) {
  v.choice({"kind", "", "Which board to read. simulated: the register-level simulated board driven by the sim "
                        "section (no hardware); linux_i2c: the real board on i2c_device."},
           b.kind, kBoardKinds);
  v.text({"i2c_device", "", "Linux I2C adapter (i2c-dev) the board is connected to."}, b.i2c_device,
         TextRule::nonempty);
  v.int_choice({"bus_speed_hz", "Hz", "I2C clock of the adapter. Linux sets it in the device tree (e.g. "
                                      "dtparam=i2c_arm_baudrate=400000 on a Raspberry Pi); the service budgets the "
                                      "sampling cycle with it and the simulated bus times transfers with it."},
               b.bus_speed_hz, kBusSpeeds, IntStyle::decimal);
  v.section({"mux", "", "TCA9548A I2C multiplexer in front of the sensors."}, [&] {
    v.boolean({"enabled", "", "The sensors sit behind the multiplexer. false: all on the adapter directly, told "
                              "apart by address alone (so at most two, 0x68 and 0x69)."},
              b.mux.enabled);
    v.integer({"address", "", "7-bit I2C address of the multiplexer (0x70 plus the A2..A0 straps)."}, b.mux.address,
              IntLimits{0x70, 0x77}, IntStyle::hex);
    v.section({"reset_gpio", "", "GPIO wired to the multiplexer's active-low RESET, pulsed to recover a stuck bus."},
              [&] { describe_gpio(v, b.mux.reset_gpio); });
  });
  v.section({"data_ready_gpio", "", "GPIO wired to the sensors' INT (data ready) output; needed by "
                                    "sampler.data_ready_mode."},
            [&] { describe_gpio(v, b.data_ready_gpio); });
  v.list({"sensors", "", "The sensors, in order: sensor k is the k-th entry (0-based).", true}, b.sensors, std::size_t{1},
         static_cast<std::size_t>(fusion::kMaxSensors),
         [](std::size_t i) { return default_sensor(static_cast<int>(i)); },
         [&](SensorConfig& s, std::size_t) { describe_sensor(v, s); });
}

template <class V>
void describe_fusion(V& v, FusionConfig& f) {
  v.real({"rate_hz", "Hz", "Output rate of the filter, and the rate the sensors are sampled at. Fractional rates "
                           "are fine (a replayed recording's rate)."},
         f.rate_hz, closed(50.0, 1000.0));
  v.choice({"world_frame", "", "World frame of the published attitude: enu (x east, y north, z up) or ned (x "
                               "north, y east, z down)."},
           f.world_frame, kWorldFrames);
  v.boolean({"use_magnetometer", "", "Fuse the magnetometers. false: 6-axis attitude whose heading drifts freely, "
                                     "for places with no usable magnetic field."},
            f.use_magnetometer);
  v.choice({"motion_model", "", "What the filter may assume about the board's linear motion. free: nothing (it may "
                                "drive away); linear acceleration is told from gravity by a low-pass. bounded: its "
                                "horizontal velocity and position stay near zero (hand-held, on a gimbal or a swaying "
                                "mast): sway is told from tilt by the velocity and displacement it would build up. "
                                "auto: the output follows bounded until the motion goes beyond travel_sigma, then "
                                "free for travel_hold_s (one filter's cost a sample while bounded is followed, two "
                                "while free is: travel_replay_s). On the simulated "
                                "board bounded and auto more than halve the error in moderate motion; in slow travel "
                                "bounded is worse than free and auto as good. See fusion/motion_switching_ekf.hpp."},
           f.motion_model, kMotionModels);
  v.real({"bounded_velocity_sigma_mps", "m/s", "With motion_model bounded or auto: how far the horizontal velocity "
                                               "strays from zero (1 sigma). Under bounded, a velocity beyond 8 sigma "
                                               "is taken for travel, not sway, and forgotten."},
         f.bounded_velocity_sigma_mps, positive(100.0));
  v.real({"bounded_position_sigma_m", "m", "With motion_model bounded or auto: how far the board strays "
                                           "horizontally from where it was (1 sigma). Under bounded, a displacement "
                                           "beyond 8 sigma is taken for travel and forgotten."},
         f.bounded_position_sigma_m, positive(1000.0));
  v.real({"travel_sigma", "sigma", "With motion_model auto: a velocity or displacement beyond this many "
                                   "bounded_*_sigma is travel, and the output follows the free model. 3 is the "
                                   "lowest that no simulated sway reached (2.5 did)."},
         f.travel_sigma, closed(1.0, 100.0));
  v.real({"travel_hold_s", "s", "With motion_model auto: after travel, the output follows the free model until "
                                "this long has passed without more."},
         f.travel_hold_s, closed(0.0, 86400.0));
  v.real({"travel_replay_s", "s", "With motion_model auto: while the output follows bounded, the free model does "
                                  "not run; at travel it starts from bounded's state of between this and twice this "
                                  "long before and catches up on the samples since (kept in memory: 2 x this x "
                                  "rate_hz). 0: both models run on every sample, twice the cost."},
         f.travel_replay_s, closed(0.0, 60.0));
  v.real({"gyro_noise_density_dps_rthz", "deg/s/sqrt(Hz)", "Gyroscope white-noise density of one sensor (MPU-9250 "
                                                           "datasheet: 0.01)."},
         f.gyro_noise_density_dps_rthz, positive(1.0));
  v.real({"accel_noise_density_ug_rthz", "ug/sqrt(Hz)", "Accelerometer white-noise density of one sensor (MPU-9250 "
                                                        "datasheet: 300)."},
         f.accel_noise_density_ug_rthz, positive(10000.0));
  v.real({"mag_noise_uT", "uT", "Magnetometer noise of one sensor per sample, 1 sigma (AK8963: about 0.6)."},
         f.mag_noise_uT, positive(100.0));
  v.real({"gyro_bias_random_walk_dps_rts", "deg/s/sqrt(s)", "How fast the gyroscope bias wanders: the process "
                                                            "noise of the filter's bias states."},
         f.gyro_bias_random_walk_dps_rts, closed(0.0, 1.0));
  v.real({"gyro_bias_initial_sigma_dps", "deg/s", "Uncertainty (1 sigma) of the gyroscope bias at start before any "
                                                  "calibration (the MPU-9250 turn-on bias is up to +-5 deg/s)."},
         f.gyro_bias_initial_sigma_dps, positive(100.0));
  v.section({"magnetic_rejection", "", "Ignoring magnetometer samples disturbed by nearby iron or magnets, so that "
                                       "heading survives them."},
            [&] {
              auto& m = f.magnetic_rejection;
              v.boolean({"enabled", "", "Reject disturbed magnetometer samples (norm, dip and innovation gate). "
                                        "false: every field sample corrects the heading."},
                        m.enabled);
              v.real({"norm_tolerance_percent", "%", "A field whose magnitude (low-passed) differs more than this "
                                                     "percentage from the learned field magnitude is disturbed."},
                     m.norm_tolerance_percent, positive(100.0));
              v.real({"dip_tolerance_deg", "deg", "A sample whose dip angle differs more than this from the learned "
                                                  "dip is disturbed."},
                     m.dip_tolerance_deg, positive(90.0));
              v.real({"min_undisturbed_time_s", "s", "The field must look undisturbed this long before it is fused "
                                                     "again."},
                     m.min_undisturbed_time_s, closed(0.0, 60.0));
              v.real({"max_rejection_time_s", "s", "A disturbed field that stays the same this long is accepted as "
                                                   "the new reference (the environment changed)."},
                     m.max_rejection_time_s, positive(3600.0));
            });
  v.section({"accel_rejection", "", "Ignoring accelerometer samples dominated by linear acceleration (taps, "
                                    "vibration, manoeuvres), so that inclination survives them."},
            [&] {
              auto& a = f.accel_rejection;
              v.boolean({"enabled", "", "Reject accelerometer samples that are not mostly gravity (norm and "
                                        "innovation gate). false: every sample corrects the tilt."},
                        a.enabled);
              v.real({"norm_tolerance_mps2", "m/s^2", "A specific force (low-passed, in the world frame) whose "
                                                      "magnitude differs more than this from gravity is rejected."},
                     a.norm_tolerance_mps2, positive(50.0));
              v.real({"max_rejection_time_s", "s", "Refused this long without a break, the accelerometer is trusted "
                                                   "again: the tilt is relearned from it and the gyroscope bias "
                                                   "uncertainty reset (the filter was sure of a wrong tilt). Counted "
                                                   "in the reset counter."},
                     a.max_rejection_time_s, positive(3600.0));
            });
  v.section({"rest_detection", "", "Detecting that the board is still, when the gyroscope bias can be measured "
                                   "directly."},
            [&] {
              auto& r = f.rest_detection;
              v.boolean({"enabled", "", "Detect rest and update the gyroscope biases from it."}, r.enabled);
              v.real({"gyro_threshold_dps", "deg/s", "Largest bias-corrected rotation rate that counts as rest."},
                     r.gyro_threshold_dps, positive(90.0));
              v.real({"accel_threshold_mps2", "m/s^2", "Largest deviation of the accelerometer from its recent mean "
                                                       "that counts as rest."},
                     r.accel_threshold_mps2, positive(50.0));
              v.real({"min_duration_s", "s", "How long both must hold before the board is at rest."},
                     r.min_duration_s, positive(60.0));
            });
  v.section({"fault_detection", "", "Finding sensors that disagree with the others or stopped working, and "
                                    "leaving them out of the combination."},
            [&] {
              auto& d = f.fault_detection;
              v.boolean({"enabled", "", "Vote the sensors against each other and exclude outliers (needs 3 or more "
                                        "sensors to tell which one is wrong)."},
                        d.enabled);
              v.real({"gyro_tolerance_dps", "deg/s", "A gyroscope further than this from the consensus is "
                                                     "excluded."},
                     d.gyro_tolerance_dps, positive(1000.0));
              v.real({"accel_tolerance_mps2", "m/s^2", "An accelerometer further than this from the consensus "
                                                       "(after lever-arm correction) is excluded."},
                     d.accel_tolerance_mps2, positive(100.0));
              v.real({"mag_tolerance_uT", "uT", "A magnetometer further than this from the consensus is excluded."},
                     d.mag_tolerance_uT, positive(1000.0));
              v.integer({"stuck_sample_count", "", "The fusion's vote: this many consecutive bit-identical "
                                                   "gyroscope (or accelerometer) samples = that channel is stuck and "
                                                   "left out. (Separately the sampler fails a chip whose 14 data "
                                                   "bytes read the same frozen_read_limit times running.)"},
                        d.stuck_sample_count, IntLimits{2, 10000}, IntStyle::decimal);
              v.integer({"error_limit", "", "Consecutive failed bus transfers before a sensor is declared failed."},
                        d.error_limit, IntLimits{1, 1000}, IntStyle::decimal);
              v.integer({"frozen_read_limit", "", "This many consecutive reads returning the very same 14 data bytes "
                                                  "= the chip's registers are frozen: it is failed and re-initialised "
                                                  "(reset), not resumed. Noise makes two equal bursts practically "
                                                  "impossible at the chip's 1 kHz output; 4 = within 50 ms at 100 "
                                                  "Hz."},
                        d.frozen_read_limit, IntLimits{2, 1000}, IntStyle::decimal);
              v.real({"retry_period_s", "s", "A failed sensor is re-initialised after this long, then after twice as "
                                             "long each time it fails again, up to retry_max_s; also the first "
                                             "back-off of the multiplexer's RESET."},
                     d.retry_period_s,
                     positive(3600.0));
              v.real({"retry_max_s", "s", "The longest wait between re-initialisations of a failed sensor (and "
                                          "between RESETs of a hung multiplexer); at least retry_period_s."},
                     d.retry_max_s, positive(86400.0));
              v.real({"retry_stable_s", "s", "A sensor that fails again sooner than this after coming back (a "
                                             "flapping connector) keeps doubling its wait; one that stayed up this "
                                             "long starts again from retry_period_s."},
                     d.retry_stable_s, closed(0.0, 86400.0));
              v.real({"recovery_time_s", "s", "How long an excluded sensor must agree with the others before it is "
                                              "fused again."},
                     d.recovery_time_s, closed(0.0, 3600.0));
            });
}

template <class V>
void describe_sampler(V& v, SamplerConfig& s) {
  v.integer({"realtime_priority", "", "SCHED_FIFO priority of the sampling thread; 0 = normal scheduling. Refused "
                                      "priorities are logged and the service runs on."},
            s.realtime_priority, IntLimits{0, 99}, IntStyle::decimal);
  v.integer({"publisher_priority", "", "SCHED_FIFO priority of the thread that takes the sampler's records and "
                                       "writes them to DDS; below realtime_priority, so sampling always wins. 0 = "
                                       "normal scheduling. Raise it (e.g. 40) when other busy processes share the "
                                       "CPUs: it shortens the latency tail, at some CPU cost per wake-up."},
            s.publisher_priority, IntLimits{0, 98}, IntStyle::decimal);
  v.boolean({"lock_memory", "", "Lock the process in RAM (mlockall) so the sampling thread never waits for a page."},
            s.lock_memory);
  v.integer({"cpu", "", "CPU the sampling thread is pinned to; -1 = any."}, s.cpu, IntLimits{-1, 1023},
            IntStyle::decimal);
  v.integer({"publisher_cpu", "", "CPU the DDS publishing thread is pinned to; -1 = any. The same CPU as "
                                  "the sampler (cpu) makes each wake-up of it by the sampler (every cycle with "
                                  "publisher_wake: every_cycle, a late record's with paced) one on that CPU "
                                  "instead of one across CPUs, which is dearer, on virtual machines especially."},
            s.publisher_cpu, IntLimits{-1, 1023}, IntStyle::decimal);
  v.boolean({"data_ready_mode", "", "Wake on the sensors' data-ready interrupt (board.data_ready_gpio) instead of "
                                    "a timer."},
            s.data_ready_mode);
  v.choice({"publisher_wake", "", "How the publishing thread learns of each record. paced: it sleeps on its own "
                                  "timer until the next record is due and the sampler wakes it only when that "
                                  "one is late, so most cycles pay no wake-up across threads (on virtual "
                                  "machines the dearest part of a cycle); a record waits at most about the "
                                  "95th percentile of the hand-off jitter. every_cycle: the sampler wakes it "
                                  "after every record, for the lowest latency."},
           s.publisher_wake, kPublisherWakes);
}

template <class V>
void describe_dds(V& v, DdsConfig& d) {
  v.integer({"domain_id", "", "DDS domain (ROS_DOMAIN_ID)."}, d.domain_id, IntLimits{0, 232}, IntStyle::decimal);
  v.text({"topic_prefix", "", "Prefix of every topic name; rt/ gives the ROS 2 names (rt/imu/data, ...)."},
         d.topic_prefix, TextRule::topic_prefix);
  v.text({"frame_id", "", "header.frame_id of every published message."}, d.frame_id, TextRule::no_space);
  v.boolean({"publish_raw", "", "Publish each sensor's calibrated sample on rt/imu{k}/data_raw."}, d.publish_raw);
  v.boolean({"publish_mag", "", "Publish the combined magnetic field on rt/imu/mag (and, with publish_raw, each "
                                "sensor's on rt/imu{k}/mag_raw); false: no magnetometer topic at all."},
            d.publish_mag);
  v.real({"health_period_s", "s", "Period of the health topic."}, d.health_period_s, closed(0.1, 3600.0));
  v.section({"security", "", "DDS Security with Cyclone's builtin plugins (PKI-DH authentication, signed "
                             "governance and permissions, AES-GCM crypto). Applies to every participant of the "
                             "service and of imuctl echo/record given the same --config. Relative paths are "
                             "relative to the config file's directory."},
            [&] {
              auto& s = d.security;
              v.boolean({"enabled", "", "Authenticate, access-control and encrypt as the governance says; every "
                                        "path below except plugin_directory is then required."},
                        s.enabled);
              v.text({"identity_ca", "", "PEM certificate of the identity CA: only participants whose identity it "
                                         "signed are accepted."},
                     s.identity_ca, TextRule::path);
              v.text({"identity_certificate", "", "PEM identity certificate of this participant (signed by "
                                                  "identity_ca)."},
                     s.identity_certificate, TextRule::path);
              v.text({"private_key", "", "PEM private key of identity_certificate (keep it readable by the service "
                                         "only)."},
                     s.private_key, TextRule::path);
              v.text({"permissions_ca", "", "PEM certificate of the CA that signed governance and permissions."},
                     s.permissions_ca, TextRule::path);
              v.text({"governance", "", "S/MIME-signed governance XML (what is protected, join access control)."},
                     s.governance, TextRule::path);
              v.text({"permissions", "", "S/MIME-signed permissions XML (which subject may publish/subscribe "
                                         "what)."},
                     s.permissions, TextRule::path);
              v.text({"plugin_directory", "", "Directory holding libdds_security_{auth,ac,crypto}.so; empty = the "
                                              "libddsc0debian directory next to the libddsc in use."},
                     s.plugin_directory, TextRule::path);
            });
  v.section({"commands", "", "Control requests over DDS: <prefix>imu_fusion/command in, "
                             "<prefix>imu_fusion/command_reply out; run like control-socket requests."},
            [&] {
              v.boolean({"enabled", "", "Take requests from DDS. false: no command reader is created at all. Turn "
                                        "on only with dds.security.enabled, or anyone on the network may send them."},
                        d.commands.enabled);
              v.names({"allow", "", "The control commands a DDS request may run; any other gets a not_allowed "
                                    "reply."},
                      d.commands.allow, control_command_names());
            });
}

template <class V>
void describe_control(V& v, ControlConfig& c) {
  v.text({"socket_path", "", "Unix socket imuctl talks to the service through."}, c.socket_path,
         TextRule::socket_path);
  v.text({"socket_group", "", "Group owning the socket; empty = the service's own group."}, c.socket_group,
         TextRule::group);
  v.integer({"socket_mode", "", "Permission bits of the socket, in octal like chmod."}, c.socket_mode,
            IntLimits{0, 0777}, IntStyle::octal);
  v.integer({"max_request_bytes", "bytes", "Largest request accepted on the socket."}, c.max_request_bytes,
            IntLimits{1024, 16777216}, IntStyle::decimal);
}

template <class V>
void describe_storage(V& v, StorageConfig& s) {
  v.text({"state_directory", "", "Where the service keeps its state (calibration, learned biases)."},
         s.state_directory, TextRule::nonempty);
  v.text({"calibration_file", "", "Calibration store; a relative path is inside state_directory."},
         s.calibration_file, TextRule::nonempty);
  v.real({"bias_save_period_s", "s", "How often learned gyroscope biases are saved; 0 = at shutdown only."},
         s.bias_save_period_s, closed(0.0, 86400.0));
}

template <class V>
void describe_logging(V& v, LoggingConfig& l) {
  v.choice({"level", "", "Least severe message logged."}, l.level, kLogLevels);
  v.integer({"rate_limit_per_s", "1/s", "How often per second one repeated message may be logged (the rest are "
                                        "counted and summarised); 0 = no limit."},
            l.rate_limit_per_s, IntLimits{0, 1000}, IntStyle::decimal);
}

template <class V>
void describe_fault(V& v, hal::sim::FaultSpec& f) {
  v.integer({"sensor", "", "Index of the faulty sensor in board.sensors (0-based); -1 = every sensor (a shock, a "
                           "magnet near the board)."},
            f.sensor, IntLimits{-1, fusion::kMaxSensors - 1}, IntStyle::decimal);
  v.choice({"kind", "", "disconnect: the sensor NACKs every transfer; stuck: its registers freeze; spikes: "
                        "occasional outliers on gyroscope and accelerometer; bias_step: the gyroscope bias jumps by "
                        "magnitude along direction; saturation: the gyroscope is driven beyond full scale; "
                        "bus_errors: transfers fail at rate magnitude; mag_disturbance: an extra magnetic field; "
                        "mux_hang: the TCA9548A stops answering until its RESET line is pulsed; stall: the bus "
                        "blocks once for magnitude s; clock_step: the wall clock (CLOCK_REALTIME) steps by magnitude "
                        "s (negative: backwards, as an NTP correction can)."},
           f.kind, kFaultKinds);
  v.real({"start_s", "s", "When the fault begins, seconds since start (active for start_s <= t < end_s)."}, f.start_s,
         closed(0.0, 1e9));
  v.real({"end_s", "s", "When it ends, seconds since start; omitted or .inf = never."}, f.end_s,
         RealLimits{0.0, std::numeric_limits<double>::max(), true, true});
  if constexpr (V::kParsing) {
    if (f.end_s >= kNever_s) f.end_s = kNever_s;  // .inf -> the simulation's own "never"
  }
  v.real({"magnitude", "", "Size by kind, 0 = the kind's default: spikes gyroscope spike rad/s (10); bias_step rad/s "
                           "(0.05); saturation extra rate rad/s (50); mag_disturbance field at the board origin uT "
                           "(20); bus_errors failure rate 0 to 1; stall how long the bus blocks, s (0.05); clock_step wall-clock step, s "
                           "(3600), the only kind that may be negative; mux_hang none (until the RESET line is "
                           "pulsed)."},
         f.magnitude, closed(-1e6, 1e6));
  v.real({"accel_magnitude_mps2", "m/s^2", "spikes: accelerometer spike size; 0 = default (50)."},
         f.accel_magnitude_mps2, closed(0.0, 1e4));
  v.real({"probability", "", "spikes: chance that a sample carries a spike; 0 = default (0.02)."}, f.probability,
         closed(0.0, 1.0));
  v.triple({"direction", "", "bias_step, saturation: direction in sensor axes; mag_disturbance: direction of the "
                             "uniform field (world axes) or of the dipole moment (board axes). Normalised when used."},
           f.direction, closed(-1000.0, 1000.0), "[x, y, z]");
  v.triple({"source_position_m", "m", "mag_disturbance: [0, 0, 0] = a uniform field in the world frame; otherwise "
                                      "a dipole fixed to the board at this point (board frame), different at each "
                                      "sensor."},
           f.source_position_m, closed(-10.0, 10.0), "[x, y, z]");
}

template <class V>
void describe_sim(V& v, hal::sim::SimulationParams& p) {
  v.integer({"seed", "", "Seed of every random process of the simulation (motion, noise, turn-on errors); the same "
                         "seed gives the same run."},
            p.seed, IntLimits{0, std::numeric_limits<long long>::max()}, IntStyle::decimal);
  v.section({"motion", "", "How the simulated board moves."}, [&] {
    auto& m = p.motion;
    v.choice({"kind", "", "rest: still at initial_ypr_deg; rotation: smooth random rotation peaking at "
                          "max_rate_dps; translation: fixed attitude, random linear acceleration peaking at "
                          "max_accel_mps2; combined: both; tumble: a slow turn through all orientations (for "
                          "calibration); spin: constant rate max_rate_dps about spin_axis_board (a rate table)."},
             m.kind, kMotionKinds);
    v.triple({"initial_ypr_deg", "deg", "Attitude at start, [yaw, pitch, roll] of the board in the world (ENU)."},
             m.initial_ypr_deg, closed(-360.0, 360.0), "[yaw, pitch, roll]");
    v.real({"max_rate_dps", "deg/s", "Peak rotation rate of rotation/combined (reached, not just bounded), and the "
                                     "rate of spin."},
           m.max_rate_dps, closed(0.0, 2000.0));
    v.real({"max_accel_mps2", "m/s^2", "Peak linear acceleration of the board origin in translation/combined."},
           m.max_accel_mps2, closed(0.0, 150.0));
    v.real({"bandwidth_hz", "Hz", "Highest frequency of the random motion; its tones lie in [bandwidth/4, "
                                  "bandwidth]."},
           m.bandwidth_hz, positive(50.0));
    v.real({"ramp_s", "s", "The motion spins up smoothly from rest over this time; 0 = full motion at once."},
           m.ramp_s, closed(0.0, 600.0));
    v.real({"tumble_period_s", "s", "tumble: the time in which gravity and field sweep every direction of the "
                                    "board."},
           m.tumble_period_s, positive(3600.0));
    v.triple({"spin_axis_board", "", "spin: the axis in board axes at the start (normalised; [0, 0, 0] = z)."},
             m.spin_axis_board, closed(-1000.0, 1000.0), "[x, y, z]");
  });
  v.section({"environment", "", "The world the board is in."}, [&] {
    auto& e = p.environment;
    v.triple({"field_world_uT", "uT", "Earth's magnetic field in the world (ENU) frame; the default is central "
                                      "Europe, 49 uT with 64 deg dip."},
             e.field_world_uT, closed(-200.0, 200.0), "[x, y, z]");
    v.real({"gravity_mps2", "m/s^2", "Local gravity."}, e.gravity_mps2, closed(9.0, 10.5));
    v.real({"temperature_degC", "degC", "Die temperature at start."}, e.temperature_degC, closed(-40.0, 85.0));
    v.real({"temperature_warmup_degC", "degC", "Self-heating after power-on: the die warms by this much; 0 = "
                                               "constant temperature."},
           e.temperature_warmup_degC, closed(-50.0, 50.0));
    v.real({"temperature_warmup_tau_s", "s", "Time constant of the warm-up."}, e.temperature_warmup_tau_s,
           positive(1e5));
  });
  v.section({"errors", "", "Error figures of every simulated MPU-9250; each sensor draws its own turn-on errors "
                           "from them. 0 turns an error off."},
            [&] {
              auto& r = p.errors;
              v.real({"gyro_noise_density_dps_rthz", "deg/s/sqrt(Hz)", "Gyroscope white-noise density."},
                     r.gyro_noise_density_dps_rthz, closed(0.0, 1.0));
              v.real({"gyro_turn_on_bias_dps", "deg/s", "Gyroscope bias at power-on, uniform in +-this per axis."},
                     r.gyro_turn_on_bias_dps, closed(0.0, 100.0));
              v.real({"gyro_bias_random_walk_dps_rts", "deg/s/sqrt(s)", "Random walk of the gyroscope bias."},
                     r.gyro_bias_random_walk_dps_rts, closed(0.0, 1.0));
              v.real({"gyro_scale_error", "", "Gyroscope scale-factor error, a fraction, uniform in +-this."},
                     r.gyro_scale_error, closed(0.0, 0.5));
              v.real({"accel_noise_density_ug_rthz", "ug/sqrt(Hz)", "Accelerometer white-noise density."},
                     r.accel_noise_density_ug_rthz, closed(0.0, 10000.0));
              v.real({"accel_bias_mps2", "m/s^2", "Accelerometer bias, uniform in +-this per axis."},
                     r.accel_bias_mps2, closed(0.0, 10.0));
              v.real({"accel_scale_error", "", "Accelerometer scale-factor error, a fraction, uniform in +-this."},
                     r.accel_scale_error, closed(0.0, 0.5));
              v.real({"misalignment_rad", "rad", "Axis misalignment, uniform in +-this per off-diagonal term."},
                     r.misalignment_rad, closed(0.0, 0.2));
              v.real({"mag_noise_uT", "uT", "Magnetometer white noise per sample, 1 sigma."}, r.mag_noise_uT,
                     closed(0.0, 100.0));
              v.real({"mag_hard_iron_uT", "uT", "Hard-iron offset, uniform in +-this per axis."},
                     r.mag_hard_iron_uT, closed(0.0, 1000.0));
              v.real({"mag_soft_iron", "", "Soft-iron distortion, uniform in +-this per (symmetric) matrix term."},
                     r.mag_soft_iron, closed(0.0, 0.9));
              v.real({"accel_bias_random_walk_mps2_rts", "m/s^2/sqrt(s)", "Random walk of the accelerometer bias."},
                     r.accel_bias_random_walk_mps2_rts, closed(0.0, 1.0));
              v.real({"gyro_bias_tempco_dps_per_degC", "deg/s/degC", "Gyroscope bias temperature coefficient, "
                                                                     "uniform in +-this per axis, times (T - 25 "
                                                                     "degC)."},
                     r.gyro_bias_tempco_dps_per_degC, closed(0.0, 1.0));
            });
  v.list({"faults", "", "Injected faults, each {sensor, kind, start_s, end_s, ...}; e.g. - {sensor: 2, kind: "
                        "spikes, start_s: 30, end_s: 40}."},
         p.faults, std::size_t{0}, kMaxFaults, [](std::size_t) { return hal::sim::FaultSpec{}; },
         [&](hal::sim::FaultSpec& f, std::size_t) { describe_fault(v, f); });
}

template <class V>
void describe_config(V& v, Config& c) {
  v.section({"board", "", "The sensor board: how it is reached and where each sensor sits."},
            [&] { describe_board(v, c.board); });
  v.section({"fusion", "", "The estimator: rate, frame, noise figures and disturbance handling."},
            [&] { describe_fusion(v, c.fusion); });
  v.section({"sampler", "", "The real-time sampling thread."}, [&] { describe_sampler(v, c.sampler); });
  v.section({"dds", "", "Publishing on Cyclone DDS (ROS 2 compatible)."}, [&] { describe_dds(v, c.dds); });
  v.section({"control", "", "The control socket imuctl uses."}, [&] { describe_control(v, c.control); });
  v.section({"storage", "", "Files the service keeps."}, [&] { describe_storage(v, c.storage); });
  v.section({"logging", "", "Log output (to the journal under systemd)."}, [&] { describe_logging(v, c.logging); });
  v.section({"sim", "", "The simulated board, used when board.kind is simulated."},
            [&] { describe_sim(v, c.sim.params); });
}

const std::vector<std::string>& schema_key_paths() {
  static const std::vector<std::string> paths = [] {
    Config c = default_config();
    c.board.sensors.resize(1);
    c.sim.params.faults.resize(1);
    Flattener f;
    describe_config(f, c);
    std::vector<std::string> out;
    for (const auto& entry : f.result) {
      std::string p = entry.first;
      for (std::size_t at; (at = p.find("[0]")) != std::string::npos;) p.replace(at, 3, "[]");
      // The key and every enclosing section, so a misplaced section is found as well.
      for (std::size_t dot = p.find('.'); dot != std::string::npos; dot = p.find('.', dot + 1))
        out.push_back(p.substr(0, dot));
      out.push_back(p);
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }();
  return paths;
}

// ---- cross-key rules ---------------------------------------------------------------------------

void check_relations(const Config& c, const Locator& at) {
  const auto& sensors = c.board.sensors;
  const auto sensor_path = [](std::size_t i) { return "board.sensors[" + std::to_string(i) + "]"; };
  for (std::size_t j = 0; j < sensors.size(); ++j) {
    for (std::size_t i = 0; i < j; ++i) {
      if (sensors[i].name == sensors[j].name)
        at.fail(sensor_path(j) + ".name", "'" + sensors[j].name + "' is already the name of " + sensor_path(i) +
                                              "; sensor names must be unique");
      if (c.board.mux.enabled && sensors[i].mux_channel == sensors[j].mux_channel)
        at.fail(sensor_path(j) + ".mux_channel",
                "channel " + std::to_string(sensors[j].mux_channel) + " is already used by " + sensor_path(i) + " (" +
                    sensors[i].name + "); each sensor needs its own multiplexer channel, allowed: 0 to 7");
      if (!c.board.mux.enabled && sensors[i].address == sensors[j].address)
        at.fail(sensor_path(j) + ".address",
                format_int(sensors[j].address, IntStyle::hex) + " is already used by " + sensor_path(i) + " (" +
                    sensors[i].name + "); without the multiplexer (board.mux.enabled: false) sensors are told "
                                      "apart by address alone, allowed: 0x68, 0x69");
    }
  }
  const FaultDetectionConfig& fd = c.fusion.fault_detection;
  if (fd.retry_max_s < fd.retry_period_s)
    at.fail("fusion.fault_detection.retry_max_s", format_real(fd.retry_max_s) +
                                                      " is below fusion.fault_detection.retry_period_s (" +
                                                      format_real(fd.retry_period_s) + "); allowed: " +
                                                      format_real(fd.retry_period_s) + " to 86400");
  if (c.sampler.publisher_priority > 0 && c.sampler.realtime_priority > 0 &&
      c.sampler.publisher_priority >= c.sampler.realtime_priority)
    at.fail("sampler.publisher_priority", std::to_string(c.sampler.publisher_priority) +
                                              " is not below sampler.realtime_priority (" +
                                              std::to_string(c.sampler.realtime_priority) +
                                              "): the publisher would delay the sampling; allowed: 0 (normal "
                                              "scheduling) or 1 to " + std::to_string(c.sampler.realtime_priority - 1));
  if (c.sampler.data_ready_mode && c.board.data_ready_gpio.line < 0)
    at.fail("sampler.data_ready_mode", "true needs the interrupt line: set board.data_ready_gpio.line (now -1 = "
                                       "not connected)");
  if (c.sampler.data_ready_mode && c.board.kind != BoardKind::linux_i2c)
    at.fail("sampler.data_ready_mode", "true needs board.kind linux_i2c: the simulated board has no interrupt line "
                                       "(its loop runs on the timer)");
  if (c.sampler.data_ready_mode) {
    // One edge a cycle: the chips' output rate must be the loop's, 1 kHz / (1 + SMPLRT_DIV).
    const double divisor = hal::mpu9250::kDlpfInternalRateHz / c.fusion.rate_hz;
    const long n = std::lround(divisor);
    if (n < 1 || n > 256 || std::abs(divisor - static_cast<double>(n)) > 1e-6) {
      at.fail("fusion.rate_hz", format_real(c.fusion.rate_hz) +
                                    " Hz is not a rate the MPU-9250 can pace with data-ready "
                                    "(sampler.data_ready_mode); allowed: 1000 Hz divided by 1 to 256, e.g. 1000, 500, "
                                    "250, 200, 125, 100, 50");
    }
    for (std::size_t i = 0; i < sensors.size(); ++i) {
      if (sensors[i].dlpf_hz == 250)
        at.fail(sensor_path(i) + ".dlpf_hz", "250 bypasses the chip's rate divider (8 kHz output): with "
                                              "sampler.data_ready_mode allowed: 5, 10, 20, 41, 92, 184");
    }
  }
  const auto& faults = c.sim.params.faults;
  for (std::size_t i = 0; i < faults.size(); ++i) {
    const std::string path = "sim.faults[" + std::to_string(i) + "]";
    const auto& f = faults[i];
    if (f.sensor < -1 || (f.sensor >= 0 && static_cast<std::size_t>(f.sensor) >= sensors.size()))
      at.fail(path + ".sensor", "sensor " + std::to_string(f.sensor) + " does not exist; allowed: 0 to " +
                                    std::to_string(static_cast<int>(sensors.size()) - 1) + ", or -1 = every sensor "
                                    "(board.sensors has " + std::to_string(sensors.size()) + " entries)");
    if (!(f.end_s > f.start_s))
      at.fail(path + ".end_s", format_real(f.end_s) + " is not after start_s (" + format_real(f.start_s) +
                                   "); allowed: > start_s, or .inf");
    if (f.magnitude < 0.0 && f.kind != hal::sim::FaultKind::clock_step)
      at.fail(path + ".magnitude", format_real(f.magnitude) + " is out of range; allowed: 0 to " + format_real(1e6) + " (0 = the "
                                                              "kind's default); only clock_step may step backwards");
    if (f.kind == hal::sim::FaultKind::bus_errors && !(f.magnitude >= 0.0 && f.magnitude <= 1.0))
      at.fail(path + ".magnitude", format_real(f.magnitude) + " is out of range; for bus_errors it is the failure "
                                                              "rate, allowed: 0 to 1 (0 = the default rate)");
  }
}

void check_security(const Config& c, const Locator& at) {
  const DdsSecurityConfig& s = c.dds.security;
  if (!s.enabled) return;
  const std::pair<const char*, const std::string*> files[] = {
      {"identity_ca", &s.identity_ca},   {"identity_certificate", &s.identity_certificate},
      {"private_key", &s.private_key},   {"permissions_ca", &s.permissions_ca},
      {"governance", &s.governance},     {"permissions", &s.permissions}};
  for (const auto& [key, value] : files) {
    const std::string path = std::string("dds.security.") + key;
    if (value->empty())
      at.fail(path, "dds.security.enabled is true but no file is given; allowed: the path of a readable file "
                    "(relative = next to the config file)");
    std::error_code ec;
    const auto status = std::filesystem::status(*value, ec);
    if (ec || !std::filesystem::exists(status))
      at.fail(path, "'" + *value + "' does not exist; allowed: the path of a readable file");
    if (!std::filesystem::is_regular_file(status)) at.fail(path, "'" + *value + "' is not a regular file");
    std::ifstream probe(*value, std::ios::binary);
    if (!probe) at.fail(path, "'" + *value + "' cannot be read: " + std::strerror(errno));
  }
  if (!s.plugin_directory.empty()) {
    for (const char* lib : {"libdds_security_auth.so", "libdds_security_ac.so", "libdds_security_crypto.so"}) {
      std::error_code ec;
      if (!std::filesystem::exists(std::filesystem::path(s.plugin_directory) / lib, ec))
        at.fail("dds.security.plugin_directory", "'" + s.plugin_directory + "' holds no " + lib +
                                                     "; allowed: a directory with libdds_security_{auth,ac,crypto}.so, "
                                                     "or empty = found at run time");
    }
  }
}

// Relative dds.security paths are relative to the directory of the file they were written in
// (so a config and its PKI can move together); made absolute here so nothing later depends on
// the working directory.
void resolve_relative_paths(Config& c, const std::string& source) {
  const std::filesystem::path dir = std::filesystem::path(source).parent_path();
  if (dir.empty()) return;  // text without a file, or a file in the working directory
  DdsSecurityConfig& s = c.dds.security;
  for (std::string* p : {&s.identity_ca, &s.identity_certificate, &s.private_key, &s.permissions_ca, &s.governance,
                         &s.permissions, &s.plugin_directory}) {
    if (!p->empty() && std::filesystem::path(*p).is_relative()) *p = (dir / *p).lexically_normal().string();
  }
}

void fill_derived(Config& c) { c.sim.params = simulation_params(c); }

Config parse_node(const YAML::Node& root, const std::string& source) {
  Config c;
  c.source_path = source;
  LocationTable locs;
  Reader reader(source, locs);
  reader.begin_root(root);
  describe_config(reader, c);
  reader.end_root();
  resolve_relative_paths(c, source);
  const Locator at(source, &locs);
  Checker checker(at);
  describe_config(checker, c);
  check_relations(c, at);
  check_security(c, at);
  fill_derived(c);
  return c;
}

}  // namespace

// ---- public API ---------------------------------------------------------------------------------

namespace {
// yaml-cpp 0.7 (Debian bookworm) loops for ever in LoadAll, allocating, on some malformed
// input (e.g. ", 0]": jbeder/yaml-cpp#1040, fixed upstream by PR #1319). A first pass with
// a bounded number of documents and an event handler that keeps nothing finds those inputs
// (and reports ordinary syntax errors the same way) before LoadAll sees them.
class DiscardEvents final : public YAML::EventHandler {
 public:
  void OnDocumentStart(const YAML::Mark&) override {}
  void OnDocumentEnd() override {}
  void OnNull(const YAML::Mark&, YAML::anchor_t) override {}
  void OnAlias(const YAML::Mark&, YAML::anchor_t) override {}
  void OnScalar(const YAML::Mark&, const std::string&, YAML::anchor_t, const std::string&) override {}
  void OnSequenceStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnMapEnd() override {}
};

// True when the text holds a bounded number of documents (LoadAll will terminate).
bool documents_bounded(const std::string& yaml_text) {
  std::istringstream in(yaml_text);
  YAML::Parser parser(in);
  DiscardEvents events;
  for (int i = 0; i < 1000; ++i)
    if (!parser.HandleNextDocument(events)) return true;
  return false;
}
}  // namespace

Config parse_config(const std::string& yaml_text, const std::string& source_name) {
  std::vector<YAML::Node> docs;
  try {
    if (!documents_bounded(yaml_text))
      throw ConfigError(source_name, 1, 0, "", "YAML syntax error: not a YAML document (stray ',', ']' or '}'?)");
    docs = YAML::LoadAll(yaml_text);
  } catch (const YAML::ParserException& e) {
    const Loc l = loc_of(e.mark);
    throw ConfigError(source_name, l.line > 0 ? l.line : 1, l.column, "", "YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    const Loc l = loc_of(e.mark);
    throw ConfigError(source_name, l.line > 0 ? l.line : 1, l.column, "", "YAML error: " + e.msg);
  }
  std::optional<YAML::Node> root;
  for (const auto& doc : docs) {
    if (doc.IsNull()) continue;
    if (root) {
      const Loc l = loc_of(doc.Mark());
      throw ConfigError(source_name, l.line > 0 ? l.line : 1, l.column, "",
                        "a second YAML document; a config file holds one");
    }
    root = doc;
  }
  try {
    return parse_node(root ? *root : YAML::Node(YAML::NodeType::Null), source_name);
  } catch (const YAML::Exception& e) {  // not expected: every access is checked first
    const Loc l = loc_of(e.mark);
    throw ConfigError(source_name, l.line > 0 ? l.line : 1, l.column, "", "YAML error: " + e.msg);
  }
}

Config load_config(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path, 0, 0, "", std::string("cannot open the config file: ") + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw ConfigError(path, 0, 0, "", std::string("cannot read the config file: ") + std::strerror(errno));
  return parse_config(text.str(), path);
}

void validate_config(const Config& config) {
  Config c = config;  // the visitors take mutable references; checking changes nothing
  const Locator at(config.source_path, nullptr);
  Checker checker(at);
  describe_config(checker, c);
  check_relations(c, at);
  check_security(c, at);
}

Config with_overrides(const Config& base, const std::vector<std::string>& assignments) {
  if (assignments.empty()) return base;
  YAML::Node root = YAML::Load(config_to_yaml(base));
  for (const auto& assignment : assignments) {
    const std::string source = "override '" + assignment + "'";
    const auto eq = assignment.find('=');
    if (eq == std::string::npos || eq == 0)
      throw ConfigError(source, 0, 0, "", "expected KEY.PATH=VALUE, e.g. fusion.rate_hz=200");
    const std::string path = assignment.substr(0, eq);
    YAML::Node value;
    try {
      value = YAML::Load(assignment.substr(eq + 1));
    } catch (const YAML::Exception& e) {
      throw ConfigError(source, 0, 0, path, "the value is not valid YAML: " + e.msg);
    }
    // "a.b[2].c" -> steps a, b, [2], c: names select section keys, [N] list entries.
    struct Step {
      std::string name;  // empty for an index
      std::size_t index = 0;
    };
    std::vector<Step> steps;
    for (std::size_t i = 0; i < path.size();) {
      if (path[i] == '[') {
        const auto close = path.find(']', i);
        const auto n = close == std::string::npos ? std::nullopt
                                                  : parse_integer(path.substr(i + 1, close - i - 1), IntStyle::decimal);
        if (!n || *n < 0 || steps.empty()) throw ConfigError(source, 0, 0, path, "a list index must follow a key, as key[N]");
        steps.push_back({"", static_cast<std::size_t>(*n)});
        i = close + 1;
        if (i < path.size() && path[i] == '.') ++i;
        continue;
      }
      const auto end = path.find_first_of(".[", i);
      const std::string name = path.substr(i, end == std::string::npos ? std::string::npos : end - i);
      if (name.empty()) throw ConfigError(source, 0, 0, path, "empty key name in the path");
      steps.push_back({name, 0});
      i = end == std::string::npos ? path.size() : (path[end] == '.' ? end + 1 : end);
    }
    if (steps.empty()) throw ConfigError(source, 0, 0, "", "expected KEY.PATH=VALUE");
    YAML::Node cur = root;
    std::string walked;
    for (std::size_t k = 0; k < steps.size(); ++k) {
      const Step& st = steps[k];
      const bool last = k + 1 == steps.size();
      if (!st.name.empty()) {
        walked = join_path(walked, st.name);
        if (!cur.IsMap()) throw ConfigError(source, 0, 0, walked, "its parent is not a section");
        if (last) {
          cur[st.name] = value;
        } else {
          if (!cur[st.name].IsDefined() || cur[st.name].IsNull())
            cur[st.name] = YAML::Node(steps[k + 1].name.empty() ? YAML::NodeType::Sequence : YAML::NodeType::Map);
          YAML::Node next = cur[st.name];
          cur.reset(next);
        }
      } else {
        if (!cur.IsSequence()) throw ConfigError(source, 0, 0, walked, "is not a list");
        walked += '[';  // (appended piecewise: GCC 12 -Wrestrict false positive on "[" + to_string)
        walked += std::to_string(st.index);
        walked += ']';
        if (st.index > cur.size())
          throw ConfigError(source, 0, 0, walked,
                            "is past the end of a list of " + std::to_string(cur.size()) + " entries (use [" +
                                std::to_string(cur.size()) + "] to append one)");
        if (st.index == cur.size()) cur.push_back(last ? value : YAML::Node(YAML::NodeType::Map));
        else if (last) cur[st.index] = value;
        if (!last) {
          YAML::Node next = cur[st.index];
          cur.reset(next);
        }
      }
    }
  }
  try {
    Config c = parse_node(root, "override");
    c.source_path = base.source_path;
    return c;
  } catch (const ConfigError& e) {
    std::string list;
    for (std::size_t k = 0; k < assignments.size(); ++k) list += (k ? " " : "") + assignments[k];
    throw ConfigError("override '" + list + "'", 0, 0, e.key_path(), e.detail());
  }
}

const std::vector<std::string>& control_command_names() {
  static const std::vector<std::string> names{"calibrate", "reload", "reset_filter", "sim_motion", "status",
                                              "version"};
  return names;
}

SensorConfig default_sensor(int index) {
  SensorConfig s;
  s.name = "imu" + std::to_string(index);
  if (index >= 0 && index < static_cast<int>(kDefaultMuxChannels.size()))
    s.mux_channel = kDefaultMuxChannels[static_cast<std::size_t>(index)];
  return s;
}

Config default_config() {
  Config c;
  c.source_path = "<defaults>";
  const std::array<std::array<double, 3>, 4> positions{{{0.0, 0.0, 0.0},
                                                        {0.0254, 0.0, 0.0},
                                                        {0.0, 0.03556, 0.0},
                                                        {0.0254, 0.03556, 0.0}}};
  for (std::size_t i = 0; i < positions.size(); ++i) {
    SensorConfig s = default_sensor(static_cast<int>(i));
    s.position_m = positions[i];
    c.board.sensors.push_back(s);
  }
  fill_derived(c);
  return c;
}

std::string config_to_yaml(const Config& config, bool with_comments) {
  Config c = config;
  Emitter e(with_comments, false);
  describe_config(e, c);
  return e.out;
}

std::string default_config_yaml() {
  Config c = default_config();
  Emitter e(true, true);
  describe_config(e, c);
  return "# imu-fusiond configuration, installed as /etc/imu-fusion/imu-fusiond.yaml.\n"
         "# Every key is shown with its default, so delete any you do not change: only board.sensors (each\n"
         "# with a name) is required. Units are in the key names (_hz, _s, _m, _deg, _dps, _uT, _mps2).\n"
         "# The key reference is config/README.md; `imu-fusiond --check-config FILE` validates a file.\n"
         "# Sensors below: the thesis board, four MPU-9250 on TCA9548A channels 2, 4, 5, 7 in a 2x2 grid.\n\n" +
         e.out;
}

void print_default_config(std::ostream& out) { out << default_config_yaml(); }

std::string config_reference_markdown() {
  Config c = default_config();
  DocWriter d;
  describe_config(d, c);
  return d.markdown();
}

std::map<std::string, std::string> flatten_config(const Config& config) {
  Config c = config;
  Flattener f;
  describe_config(f, c);
  return std::move(f.result);
}

bool is_live_reloadable(const std::string& key_path) {
  // Only what Service::reload() applies. The filter's parameters belong to the sampling thread's
  // estimator, built at start: they need a restart.
  return key_path == "logging.level" || key_path == "dds.health_period_s" ||
         key_path == "storage.bias_save_period_s";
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
    if (ch.live) live.push_back(std::move(line));
    else if (needs_restart) needs_restart->push_back(std::move(line));
  }
  return live;
}

fusion::Mat3 R_board_from_sensor(const SensorConfig& sensor) {
  return fusion::rotation_from_yaw_pitch_roll(fusion::deg_to_rad(sensor.rotation_deg[0]),
                                              fusion::deg_to_rad(sensor.rotation_deg[1]),
                                              fusion::deg_to_rad(sensor.rotation_deg[2]));
}

fusion::Vec3 position_m(const SensorConfig& sensor) {
  return {sensor.position_m[0], sensor.position_m[1], sensor.position_m[2]};
}

hal::sim::SimulationParams simulation_params(const Config& config) {
  hal::sim::SimulationParams p = config.sim.params;
  p.sensors.clear();
  for (const auto& s : config.board.sensors) {
    hal::sim::SensorPlacement placement;
    placement.name = s.name;
    placement.position_m = position_m(s);
    placement.R_board_from_sensor = R_board_from_sensor(s);
    p.sensors.push_back(std::move(placement));
  }
  return p;
}

std::string calibration_path(const StorageConfig& storage) {
  return (std::filesystem::path(storage.state_directory) / storage.calibration_file).string();
}

const char* to_string(BoardKind kind) { return name_of(kind, kBoardKinds); }
const char* to_string(LogLevel level) { return name_of(level, kLogLevels); }
const char* world_frame_name(fusion::WorldFrame frame) { return name_of(frame, kWorldFrames); }
const char* motion_model_name(MotionModel model) { return name_of(model, kMotionModels); }

}  // namespace imu::daemon
