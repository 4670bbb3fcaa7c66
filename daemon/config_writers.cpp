// Config -> text: the YAML of a config (optionally commented: config/imu-fusiond.yaml is the
// commented default), and the Markdown key reference (the tables of config/README.md).
#include <algorithm>
#include <ostream>
#include <sstream>
#include <type_traits>
#include <utility>

#include "daemon/config.hpp"
#include "daemon/config_schema.hpp"
#include "daemon/config_values.hpp"
#include "daemon/sim_config.hpp"

namespace imu::daemon {

using namespace config_detail;

namespace {

// ---- Emitter -----------------------------------------------------------------------------------

// What a key's comment says besides its meaning: unit, default, allowed values.
struct Facts {
  std::string type;
  std::string allowed;
};

Facts facts_real(const RealLimits& lim) {
  return {lim.allow_infinity ? "number or .inf" : "number", allowed_real(lim)};
}
Facts facts_int(const IntLimits& lim, IntStyle style) {
  return {style == IntStyle::octal ? "octal integer"
          : style == IntStyle::hex ? "integer (hex)"
                                   : "integer",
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
  void text(const Key& k, const std::string& x, TextRule rule) {
    scalar(k, format_text(x), {"text", allowed_text(rule)});
  }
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
      if (k.required)
        text += " Required.";
      else if (defaults_ && !value.empty())
        text += " Default: " + value + ".";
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
    if (c == '|')
      out += "\\|";
    else
      out += c;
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

}  // namespace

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

}  // namespace imu::daemon
