#include "daemon/config_values.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>

namespace imu::daemon::config_detail {
namespace {

constexpr std::size_t kMaxSocketPathBytes = 107;  // sizeof(sockaddr_un::sun_path) - 1

}  // namespace

std::string join_path(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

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
      if (digits.size() < 2) digits.insert(digits.begin(), '0');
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
  std::string s(1, '[');  // (built piecewise: GCC 12 -Wrestrict false positive on "[" + string)
  s += format_real(v[0]);
  s += ", ";
  s += format_real(v[1]);
  s += ", ";
  s += format_real(v[2]);
  return s + "]";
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
                                                             "null", "y",     "n",   "~",  ""};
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

std::string with_unit(const std::string& text, const char* unit) { return (unit && *unit) ? text + " " + unit : text; }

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
  if (low || x > lim.max) return format_real(x) + " is out of range; allowed: " + with_unit(allowed_real(lim), unit);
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

Loc loc_of(const YAML::Mark& m) {
  if (m.is_null() || m.line < 0) return {};
  return {m.line + 1, m.column + 1};
}

}  // namespace imu::daemon::config_detail
