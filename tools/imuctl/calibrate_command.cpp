// imuctl calibrate {mag,gyro,accel}: per-sensor calibration from a recording (offline form).
//
//   imuctl calibrate mag --input IN.csv[.gz] --sensor K --output CAL.yaml
//
// Reads sensor K's samples from a replay CSV (hal::ReplayCsvReader), runs the fusion-library
// fit and writes the contract's single-sensor calibration file atomically. A recording that
// cannot give a trustworthy calibration (too little orientation coverage, missing faces, not
// still long enough) is refused with exit 65 and a message naming what is missing; the output
// file is then left untouched.
//
// Extension point for the online form (through the running daemon): every kind is a
// `Collector` fed one fusion::ImuSample at a time and finished into an `Outcome`. The
// offline source is read_recording(); an online source would feed the same collectors from
// the daemon (selected by --socket/--config instead of --input) and reuse finish_and_write().
// It is not implemented: without --input the command says so and exits 2.
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include "daemon/calibration_store.hpp"
#include "fusion/accel_calibration.hpp"
#include "fusion/gyro_bias_calibration.hpp"
#include "fusion/mag_calibration.hpp"
#include "hal/recording/replay_csv.hpp"
#include "tools/imuctl/command_registry.hpp"

namespace imu::tools {
namespace {

constexpr int kExitNoInput = 66;      // EX_NOINPUT: input file missing or unreadable
constexpr int kExitCantCreate = 73;   // EX_CANTCREAT: output not writable

enum class Kind { kMag, kGyro, kAccel };

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::kMag: return "mag";
    case Kind::kGyro: return "gyro";
    case Kind::kAccel: return "accel";
  }
  return "?";
}

struct CalibrateOptions {
  std::string input;
  std::string output;
  int sensor = 0;
  bool merge = false;
  bool json = false;
  // mag
  double min_coverage = fusion::MagFitParams{}.min_coverage;
  bool no_refine = false;
  // accel
  double gravity_mps2 = fusion::kStandardGravity_mps2;
  // gyro
  double min_still_s = 5.0;
};

// What a finished calibration contributes to the file, plus what to tell the operator.
struct Outcome {
  bool ok = false;
  std::string refusal;               // why not, naming what is missing
  YAML::Node keys{YAML::NodeType::Map};  // top-level keys to write
  nlohmann::json summary = nlohmann::json::object();
};

void emit_vec(YAML::Node& node, const std::string& key, const fusion::Vec3& v) {
  YAML::Node seq(YAML::NodeType::Sequence);
  for (int i = 0; i < 3; ++i) seq.push_back(v(i));
  seq.SetStyle(YAML::EmitterStyle::Flow);
  node[key] = seq;
}

void emit_mat(YAML::Node& node, const std::string& key, const fusion::Mat3& m) {
  YAML::Node rows(YAML::NodeType::Sequence);
  for (int r = 0; r < 3; ++r) {
    YAML::Node row(YAML::NodeType::Sequence);
    for (int c = 0; c < 3; ++c) row.push_back(m(r, c));
    row.SetStyle(YAML::EmitterStyle::Flow);
    rows.push_back(row);
  }
  rows.SetStyle(YAML::EmitterStyle::Flow);
  node[key] = rows;
}

nlohmann::json json_vec(const fusion::Vec3& v) { return {v(0), v(1), v(2)}; }
nlohmann::json json_mat(const fusion::Mat3& m) {
  return {json_vec(m.row(0).transpose()), json_vec(m.row(1).transpose()),
          json_vec(m.row(2).transpose())};
}

// ---- The three kinds, each a collector fed sample by sample ---------------------------------

class Collector {
 public:
  virtual ~Collector() = default;
  virtual void add(const fusion::ImuSample& sample) = 0;
  virtual Outcome finish() = 0;
  // True when the recording has the quantity this kind needs (checked after reading).
  virtual bool saw_quantity() const = 0;
  virtual const char* quantity() const = 0;
};

class MagCollector final : public Collector {
 public:
  explicit MagCollector(const CalibrateOptions& o) {
    params_.min_coverage = o.min_coverage;
    params_.refine = !o.no_refine;
  }
  void add(const fusion::ImuSample& s) override {
    if (s.has_mag) field_uT_.push_back(s.field_uT);
  }
  bool saw_quantity() const override { return !field_uT_.empty(); }
  const char* quantity() const override { return "magnetometer (mag{K}_x..z)"; }
  Outcome finish() override {
    const fusion::MagFitResult fit = fusion::fit_mag_calibration(field_uT_, params_);
    Outcome out;
    out.summary = {{"kind", "mag"},
                   {"status", fusion::to_string(fit.status)},
                   {"samples", fit.samples},
                   {"coverage", fit.coverage.fraction},
                   {"regions_hit", fit.coverage.regions_hit},
                   {"regions", fusion::kCoverageRegions}};
    if (!fit.ok()) {
      out.refusal = fit.message;
      return out;
    }
    out.ok = true;
    emit_vec(out.keys, "hard_iron_uT", fit.hard_iron_uT);
    emit_mat(out.keys, "soft_iron", fit.soft_iron);
    out.keys["residual_uT"] = fit.residual_uT;
    out.keys["coverage"] = fit.coverage.fraction;
    out.keys["field_norm_uT"] = fit.field_norm_uT;
    out.keys["samples"] = static_cast<long long>(fit.samples);
    out.summary["hard_iron_uT"] = json_vec(fit.hard_iron_uT);
    out.summary["soft_iron"] = json_mat(fit.soft_iron);
    out.summary["residual_uT"] = fit.residual_uT;
    out.summary["algebraic_residual_uT"] = fit.algebraic_residual_uT;
    out.summary["field_norm_uT"] = fit.field_norm_uT;
    out.summary["outliers_rejected"] = fit.outliers_rejected;
    out.summary["soft_iron_sigma"] = fit.soft_iron_sigma;
    out.summary["hard_iron_sigma_uT"] = fit.hard_iron_sigma_uT;
    return out;
  }

 private:
  fusion::MagFitParams params_;
  std::vector<fusion::Vec3> field_uT_;
};

class GyroCollector final : public Collector {
 public:
  explicit GyroCollector(const CalibrateOptions& o) : calibrator_(params_from(o)) {}
  void add(const fusion::ImuSample& s) override {
    seen_ = seen_ || s.has_gyro;
    if (s.has_gyro) calibrator_.add(s);
  }
  bool saw_quantity() const override { return seen_; }
  const char* quantity() const override { return "gyro (gyr{K}_x..z)"; }
  Outcome finish() override {
    const fusion::GyroBiasEstimate e = calibrator_.estimate();
    Outcome out;
    out.summary = {{"kind", "gyro"},
                   {"still_samples", e.still_samples},
                   {"total_samples", e.total_samples},
                   {"still_fraction", e.still_fraction}};
    if (!e.ready) {
      char buf[320];
      std::snprintf(buf, sizeof buf,
                    "not still long enough: %lld still gyro samples (%.0f %% of %lld), need %lld; "
                    "leave the board untouched on a steady surface for at least %.0f s",
                    static_cast<long long>(e.still_samples), 100.0 * e.still_fraction,
                    static_cast<long long>(e.total_samples),
                    static_cast<long long>(calibrator_.params().min_still_samples),
                    min_still_s_);
      out.refusal = buf;
      return out;
    }
    out.ok = true;
    emit_vec(out.keys, "gyro_bias_radps", e.bias_radps);
    emit_vec(out.keys, "gyro_std_radps", e.std_radps);
    out.keys["gyro_samples"] = static_cast<long long>(e.still_samples);
    out.keys["gyro_still_fraction"] = e.still_fraction;
    out.summary["gyro_bias_radps"] = json_vec(e.bias_radps);
    out.summary["gyro_std_radps"] = json_vec(e.std_radps);
    out.summary["standard_error_radps"] = json_vec(e.standard_error_radps);
    return out;
  }

 private:
  fusion::GyroBiasParams params_from(const CalibrateOptions& o) {
    fusion::GyroBiasParams p;
    min_still_s_ = o.min_still_s;
    // Rate-independent: the recording's rate is not known before reading; 100 Hz nominal.
    p.min_still_samples = static_cast<std::int64_t>(std::ceil(o.min_still_s * 100.0));
    return p;
  }
  double min_still_s_ = 5.0;
  fusion::GyroBiasCalibrator calibrator_;
  bool seen_ = false;
};

class AccelCollector final : public Collector {
 public:
  explicit AccelCollector(const CalibrateOptions& o) : params_(params_from(o)), poses_(params_) {}
  void add(const fusion::ImuSample& s) override {
    seen_ = seen_ || s.has_accel;
    poses_.add(s);
  }
  bool saw_quantity() const override { return seen_; }
  const char* quantity() const override { return "accelerometer (acc{K}_x..z)"; }
  Outcome finish() override {
    poses_.finish();
    const fusion::AccelFitResult fit = fusion::fit_accel_calibration(poses_.poses(), params_);
    Outcome out;
    out.summary = {{"kind", "accel"},
                   {"status", fusion::to_string(fit.status)},
                   {"poses", fit.poses},
                   {"distinct_orientations", fit.distinct_orientations},
                   {"faces_missing", fusion::describe_missing_faces(fit.faces_seen)}};
    if (!fit.ok()) {
      out.refusal = fit.message;
      if (poses_.overflow()) out.refusal += " (pose table full: later poses were dropped)";
      return out;
    }
    out.ok = true;
    emit_vec(out.keys, "accel_bias_mps2", fit.bias_mps2);
    emit_mat(out.keys, "accel_correction", fit.correction);
    out.keys["accel_residual_mps2"] = fit.residual_mps2;
    out.keys["accel_face_residual_deg"] = fit.face_residual_deg;
    out.keys["accel_poses"] = fit.poses;
    out.summary["accel_bias_mps2"] = json_vec(fit.bias_mps2);
    out.summary["accel_correction"] = json_mat(fit.correction);
    out.summary["accel_residual_mps2"] = fit.residual_mps2;
    out.summary["accel_face_residual_deg"] = fit.face_residual_deg;
    return out;
  }

 private:
  static fusion::AccelCalibrationParams params_from(const CalibrateOptions& o) {
    fusion::AccelCalibrationParams p;
    p.gravity_mps2 = o.gravity_mps2;
    return p;
  }
  fusion::AccelCalibrationParams params_;
  fusion::AccelPoseCollector poses_;
  bool seen_ = false;
};

std::unique_ptr<Collector> make_collector(Kind kind, const CalibrateOptions& o) {
  switch (kind) {
    case Kind::kMag: return std::make_unique<MagCollector>(o);
    case Kind::kGyro: return std::make_unique<GyroCollector>(o);
    case Kind::kAccel: return std::make_unique<AccelCollector>(o);
  }
  return nullptr;
}

// ---- Offline source -------------------------------------------------------------------------

// Feeds every row's sample of sensor K to the collector. Returns an exit code (0 = read ok).
int read_recording(const CalibrateOptions& o, Kind kind, Collector& collector) {
  const std::string prog = std::string("imuctl calibrate ") + kind_name(kind);
  {
    std::ifstream probe(o.input, std::ios::binary);
    if (!probe) {
      std::fprintf(stderr, "%s: cannot open %s\n", prog.c_str(), o.input.c_str());
      return kExitNoInput;
    }
  }
  try {
    hal::ReplayCsvReader reader(o.input, o.sensor + 1);
    if (kind == Kind::kMag && !reader.has_mag(o.sensor)) {
      std::fprintf(stderr, "%s: %s has no mag%d_x, mag%d_y, mag%d_z columns\n", prog.c_str(),
                   o.input.c_str(), o.sensor, o.sensor, o.sensor);
      return kExitDataError;
    }
    hal::ReplayRow row;
    while (reader.next(row)) collector.add(row.sensors[static_cast<std::size_t>(o.sensor)]);
  } catch (const hal::ReplayCsvError& e) {
    std::fprintf(stderr, "%s: %s\n", prog.c_str(), e.what());
    return kExitDataError;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s: %s\n", prog.c_str(), o.input.c_str(), e.what());
    return kExitDataError;
  }
  if (!collector.saw_quantity()) {
    std::fprintf(stderr, "%s: %s holds no %s samples for sensor %d\n", prog.c_str(),
                 o.input.c_str(), collector.quantity(), o.sensor);
    return kExitDataError;
  }
  return kExitOk;
}

// ---- Output ---------------------------------------------------------------------------------

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

int finish_and_write(const CalibrateOptions& o, Kind kind, Collector& collector) {
  const std::string prog = std::string("imuctl calibrate ") + kind_name(kind);
  Outcome outcome = collector.finish();
  outcome.summary["sensor"] = o.sensor;
  outcome.summary["input"] = o.input;
  if (!outcome.ok) {
    if (o.json) {
      outcome.summary["ok"] = false;
      outcome.summary["error"] = outcome.refusal;
      std::printf("%s\n", outcome.summary.dump().c_str());
    }
    std::fprintf(stderr, "%s: refused: %s\n", prog.c_str(), outcome.refusal.c_str());
    return kExitDataError;
  }

  YAML::Node root(YAML::NodeType::Map);
  if (o.merge) {
    std::ifstream existing(o.output);
    if (existing) {
      try {
        root = YAML::LoadFile(o.output);
      } catch (const YAML::Exception& e) {
        std::fprintf(stderr, "%s: --merge: %s:%d: %s\n", prog.c_str(), o.output.c_str(),
                     e.mark.line + 1, e.msg.c_str());
        return kExitDataError;
      }
      if (!root.IsMap()) {
        std::fprintf(stderr, "%s: --merge: %s is not a YAML map\n", prog.c_str(), o.output.c_str());
        return kExitDataError;
      }
    }
  }
  for (const auto& kv : outcome.keys) root[kv.first.as<std::string>()] = kv.second;
  root["sensor"] = o.sensor;
  root[std::string(kind_name(kind)) + "_source"] = o.input;
  root[std::string(kind_name(kind)) + "_calibrated_utc"] = utc_now();

  YAML::Emitter out;
  out.SetDoublePrecision(12);
  out << YAML::Comment(
      "imuctl calibrate: one sensor's calibration, in its own axes. "
      "m_cal = soft_iron * (m_raw - hard_iron_uT); a_cal = accel_correction * (a_raw - "
      "accel_bias_mps2); w_cal = w_raw - gyro_bias_radps");
  out << root;
  if (!out.good()) {
    std::fprintf(stderr, "%s: cannot format the output: %s\n", prog.c_str(), out.GetLastError().c_str());
    return kExitFailure;
  }
  const std::string error = daemon::write_file_atomically(o.output, std::string(out.c_str()) + "\n");
  if (!error.empty()) {
    std::fprintf(stderr, "%s: %s\n", prog.c_str(), error.c_str());
    return kExitCantCreate;
  }
  outcome.summary["ok"] = true;
  outcome.summary["output"] = o.output;
  if (o.json) {
    std::printf("%s\n", outcome.summary.dump().c_str());
  } else {
    std::printf("%s calibration of sensor %d written to %s\n", kind_name(kind), o.sensor,
                o.output.c_str());
    for (const auto& kv : outcome.keys)
      std::printf("  %s: %s\n", kv.first.as<std::string>().c_str(),
                  YAML::Dump(kv.second).c_str());
  }
  return kExitOk;
}

int run(const CalibrateOptions& o, Kind kind) {
  const std::string prog = std::string("imuctl calibrate ") + kind_name(kind);
  if (o.input.empty()) {
    // The online form (collect through the running daemon) belongs here; not available yet.
    std::fprintf(stderr,
                 "%s: --input FILE is required: only the offline form (from a recording) is "
                 "available in this version; record one with 'imuctl record'\n",
                 prog.c_str());
    return kExitUsage;
  }
  if (o.output.empty()) {
    std::fprintf(stderr, "%s: --output CAL.yaml is required\n", prog.c_str());
    return kExitUsage;
  }
  std::unique_ptr<Collector> collector = make_collector(kind, o);
  const int read = read_recording(o, kind, *collector);
  if (read != kExitOk) return read;
  return finish_and_write(o, kind, *collector);
}

CLI::App* add_common(CLI::App* sub, CalibrateOptions& o) {
  sub->add_option("--input,-i", o.input, "Recording to calibrate from: replay CSV, plain or gzip");
  sub->add_option("--sensor,-s", o.sensor, "Sensor index K (columns gyr{K}_*, acc{K}_*, mag{K}_*)")
      ->check(CLI::Range(0, fusion::kMaxSensors - 1))
      ->capture_default_str();
  sub->add_option("--output,-o", o.output, "Calibration file to write (atomically)");
  sub->add_flag("--merge", o.merge,
                "Keep the other keys of an existing output file (e.g. put gyro, accel and mag "
                "into one file)");
  sub->add_flag("--json", o.json, "Print the result as one JSON object");
  return sub;
}

const RegisterCommand kCalibrate{"calibrate", 20, [](CLI::App& app) -> CommandRunner {
  auto options = std::make_shared<CalibrateOptions>();
  CLI::App* cal = app.add_subcommand("calibrate", "Calibrate one sensor's magnetometer, gyro or accelerometer");
  cal->require_subcommand(1);
  cal->footer(
      "Examples:\n"
      "  imuctl calibrate mag --input tumble.csv.gz --sensor 0 --output imu0.yaml\n"
      "  imuctl calibrate gyro --input still.csv --sensor 0 --output imu0.yaml --merge\n"
      "  imuctl calibrate accel --input faces.csv --sensor 0 --output imu0.yaml --merge\n"
      "Exit status: 0 written, 2 usage, 65 input refused (what is missing is printed), "
      "66 input unreadable, 73 output not writable.");

  CLI::App* mag = add_common(
      cal->add_subcommand("mag", "Hard and soft iron from a recording that tumbles the board"),
      *options);
  mag->add_option("--min-coverage", options->min_coverage,
                  "Share of the 32 field-direction regions that must be seen")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  mag->add_flag("--no-refine", options->no_refine,
                "Algebraic ellipsoid fit only (no Levenberg-Marquardt refinement)");
  mag->footer(
      "Turn the board slowly through every orientation (a tumble, or turns about x, y and z "
      "in turn) away from steel and magnets. Writes hard_iron_uT, soft_iron (m_cal = soft_iron "
      "* (m_raw - hard_iron_uT)), residual_uT, coverage, field_norm_uT, samples.\n"
      "Example:\n  imuctl calibrate mag --input tumble.csv.gz --sensor 2 --output imu2.yaml");

  CLI::App* gyro = add_common(
      cal->add_subcommand("gyro", "Gyro bias from a recording with the board at rest"), *options);
  gyro->add_option("--min-still", options->min_still_s, "Seconds of stillness needed (at 100 Hz)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  gyro->footer(
      "Leave the board untouched for 10 s or more. Writes gyro_bias_radps (w_cal = w_raw - "
      "gyro_bias_radps), gyro_std_radps, gyro_samples, gyro_still_fraction.\n"
      "Example:\n  imuctl calibrate gyro --input still.csv --sensor 0 --output imu0.yaml --merge");

  CLI::App* accel = add_common(
      cal->add_subcommand("accel", "Accelerometer bias, scale and misalignment from six faces"),
      *options);
  accel->add_option("--gravity", options->gravity_mps2, "Local gravity [m/s^2]")
      ->check(CLI::Range(9.7, 9.9))
      ->capture_default_str();
  accel->footer(
      "Rest the board still for 2 s or more on each of its six faces (+x, -x, +y, -y, +z, -z "
      "up), moving it in between. Writes accel_bias_mps2, accel_correction (a_cal = "
      "accel_correction * (a_raw - accel_bias_mps2)), accel_residual_mps2, accel_poses.\n"
      "Example:\n  imuctl calibrate accel --input faces.csv --sensor 0 --output imu0.yaml --merge");

  return [options, mag, gyro, accel]() -> int {
    if (mag->parsed()) return run(*options, Kind::kMag);
    if (gyro->parsed()) return run(*options, Kind::kGyro);
    if (accel->parsed()) return run(*options, Kind::kAccel);
    std::fprintf(stderr, "imuctl calibrate: give mag, gyro or accel; see imuctl calibrate --help\n");
    return kExitUsage;
  };
}};

}  // namespace
}  // namespace imu::tools
