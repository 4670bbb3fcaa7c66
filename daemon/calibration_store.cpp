#include "daemon/calibration_store.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <sstream>
#include <stdexcept>

namespace imu::daemon {
namespace {

constexpr const char* kFormat = "imu-fusion-calibration";
constexpr int kVersion = 1;

std::string where(const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  return mark.line >= 0 ? std::to_string(mark.line + 1) : "?";
}

// A value of the wrong type is refused naming the file, line and key (yaml-cpp's own
// conversion error names neither).
template <class T>
T read_as(const YAML::Node& value, const std::string& key, const std::string& file) {
  try {
    return value.as<T>();
  } catch (const YAML::Exception&) {
    throw std::runtime_error(file + ":" + where(value) + ": '" + key + "' has a value of the wrong type");
  }
}

fusion::Vec3 read_vec3(const YAML::Node& node, const std::string& key, const std::string& file) {
  const YAML::Node v = node[key];
  if (!v || !v.IsSequence() || v.size() != 3)
    throw std::runtime_error(file + ":" + where(v ? v : node) + ": '" + key + "' must be a list of 3 numbers");
  fusion::Vec3 out;
  for (int i = 0; i < 3; ++i) out[i] = read_as<double>(v[static_cast<std::size_t>(i)], key, file);
  return out;
}

fusion::Mat3 read_mat3(const YAML::Node& node, const std::string& key, const std::string& file) {
  const YAML::Node m = node[key];
  if (!m || !m.IsSequence() || m.size() != 3)
    throw std::runtime_error(file + ":" + where(m ? m : node) + ": '" + key + "' must be a 3x3 list of lists");
  fusion::Mat3 out;
  for (std::size_t r = 0; r < 3; ++r) {
    const YAML::Node row = m[r];
    if (!row.IsSequence() || row.size() != 3)
      throw std::runtime_error(file + ":" + where(row) + ": '" + key + "' row " + std::to_string(r) +
                               " must have 3 numbers");
    for (std::size_t c = 0; c < 3; ++c)
      out(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = read_as<double>(row[c], key, file);
  }
  return out;
}

void emit_vec3(YAML::Emitter& out, const char* key, const fusion::Vec3& v) {
  out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginSeq << v[0] << v[1] << v[2] << YAML::EndSeq;
}

void emit_mat3(YAML::Emitter& out, const char* key, const fusion::Mat3& m) {
  out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int r = 0; r < 3; ++r) out << YAML::Flow << YAML::BeginSeq << m(r, 0) << m(r, 1) << m(r, 2) << YAML::EndSeq;
  out << YAML::EndSeq;
}

StoredCalibration parse_entry(const YAML::Node& node, const std::string& file) {
  StoredCalibration e;
  if (!node.IsMap()) throw std::runtime_error(file + ":" + where(node) + ": each sensor entry must be a map");
  if (!node["key"]) throw std::runtime_error(file + ":" + where(node) + ": entry without 'key'");
  e.key = read_as<std::string>(node["key"], "key", file);
  if (node["name"]) e.name = read_as<std::string>(node["name"], "name", file);
  if (node["updated_utc"]) e.updated_utc = read_as<std::string>(node["updated_utc"], "updated_utc", file);
  if (node["gyro_bias_radps"]) {
    e.calibration.gyro_bias_radps = read_vec3(node, "gyro_bias_radps", file);
    e.has_gyro = true;
  }
  if (node["accel_bias_mps2"] || node["accel_correction"]) {
    if (node["accel_bias_mps2"]) e.calibration.accel_bias_mps2 = read_vec3(node, "accel_bias_mps2", file);
    if (node["accel_correction"]) e.calibration.accel_correction = read_mat3(node, "accel_correction", file);
    e.has_accel = true;
  }
  if (node["hard_iron_uT"] || node["soft_iron"]) {
    if (node["hard_iron_uT"]) e.calibration.hard_iron_uT = read_vec3(node, "hard_iron_uT", file);
    if (node["soft_iron"]) e.calibration.soft_iron = read_mat3(node, "soft_iron", file);
    e.has_mag = true;
  }
  if (node["mag_residual_uT"]) e.mag_residual_uT = read_as<double>(node["mag_residual_uT"], "mag_residual_uT", file);
  if (node["mag_coverage"]) e.mag_coverage = read_as<double>(node["mag_coverage"], "mag_coverage", file);
  if (node["accel_residual_mps2"])
    e.accel_residual_mps2 = read_as<double>(node["accel_residual_mps2"], "accel_residual_mps2", file);
  return e;
}

}  // namespace

std::string utc_timestamp_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

const char* to_string(CalibrationFileState state) {
  switch (state) {
    case CalibrationFileState::loaded: return "loaded";
    case CalibrationFileState::missing: return "missing";
    case CalibrationFileState::corrupt: return "corrupt";
    case CalibrationFileState::unusable: return "unusable";
  }
  return "unknown";
}

std::string calibration_key(const std::string& bus, bool mux_enabled, int mux_address, int mux_channel, int address) {
  char buffer[128];
  if (mux_enabled) {
    std::snprintf(buffer, sizeof buffer, "%s:mux0x%02x:ch%d:0x%02x", bus.c_str(), mux_address, mux_channel, address);
  } else {
    std::snprintf(buffer, sizeof buffer, "%s:0x%02x", bus.c_str(), address);
  }
  return buffer;
}

CalibrationLoadResult load_calibration_store(const std::string& path) {
  CalibrationLoadResult result;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    result.state = CalibrationFileState::missing;
    result.message = path + ": no calibration file yet (" + std::strerror(errno) + "); using identity";
    return result;
  }
  try {
    const YAML::Node root = YAML::LoadFile(path);
    if (!root.IsMap()) throw std::runtime_error(path + ":1: not a calibration store (expected a map)");
    if (!root["format"] || root["format"].as<std::string>() != kFormat)
      throw std::runtime_error(path + ":" + where(root) + ": 'format' must be " + kFormat);
    if (!root["version"] || root["version"].as<int>() != kVersion)
      throw std::runtime_error(path + ": unsupported version (this daemon reads version " + std::to_string(kVersion) +
                               ")");
    const YAML::Node sensors = root["sensors"];
    if (!sensors || !sensors.IsSequence()) throw std::runtime_error(path + ": 'sensors' list missing");
    for (const YAML::Node& node : sensors) {
      StoredCalibration entry = parse_entry(node, path);
      if (!fusion::is_usable(entry.calibration)) {
        result.message += (result.message.empty() ? "" : "; ") + path + ":" + where(node) + ": calibration of '" +
                          entry.key + "' is not usable (non-finite or singular); identity used for it";
        continue;
      }
      result.entries[entry.key] = std::move(entry);
    }
    result.state = result.message.empty() ? CalibrationFileState::loaded : CalibrationFileState::unusable;
  } catch (const YAML::Exception& e) {
    result.state = CalibrationFileState::corrupt;
    result.entries.clear();
    result.message =
        path + ":" + std::to_string(e.mark.line + 1) + ": corrupt calibration file (" + e.msg + "); using identity";
  } catch (const std::exception& e) {
    result.state = CalibrationFileState::corrupt;
    result.entries.clear();
    result.message = std::string(e.what()) + "; using identity";
  }
  return result;
}

std::string write_file_atomically(const std::string& path, const std::string& text) {
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  std::string temp = path + ".tmp-XXXXXX";
  const int fd = ::mkstemp(temp.data());
  if (fd < 0) return "cannot create a temporary file next to " + path + ": " + std::strerror(errno);
  ::fchmod(fd, 0640);
  std::size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string reason = std::strerror(errno);
      ::close(fd);
      ::unlink(temp.c_str());
      return "cannot write " + temp + ": " + reason;
    }
    written += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    ::unlink(temp.c_str());
    return "cannot fsync " + temp + ": " + reason;
  }
  ::close(fd);
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(temp.c_str());
    return "cannot rename " + temp + " to " + path + ": " + reason;
  }
  // The rename is durable only once the directory entry is on disk.
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return {};
}

std::string save_calibration_store(const std::string& path, const std::map<std::string, StoredCalibration>& entries) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::Comment(
      "imu-fusiond calibration store: written by the daemon, atomically. m_cal = soft_iron * (m_raw - hard_iron)");
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << kFormat;
  out << YAML::Key << "version" << YAML::Value << kVersion;
  out << YAML::Key << "sensors" << YAML::Value << YAML::BeginSeq;
  for (const auto& [key, e] : entries) {
    out << YAML::BeginMap;
    out << YAML::Key << "key" << YAML::Value << key;
    out << YAML::Key << "name" << YAML::Value << e.name;
    out << YAML::Key << "updated_utc" << YAML::Value << (e.updated_utc.empty() ? utc_timestamp_now() : e.updated_utc);
    if (e.has_gyro) emit_vec3(out, "gyro_bias_radps", e.calibration.gyro_bias_radps);
    if (e.has_accel) {
      emit_vec3(out, "accel_bias_mps2", e.calibration.accel_bias_mps2);
      emit_mat3(out, "accel_correction", e.calibration.accel_correction);
      out << YAML::Key << "accel_residual_mps2" << YAML::Value << e.accel_residual_mps2;
    }
    if (e.has_mag) {
      emit_vec3(out, "hard_iron_uT", e.calibration.hard_iron_uT);
      emit_mat3(out, "soft_iron", e.calibration.soft_iron);
      out << YAML::Key << "mag_residual_uT" << YAML::Value << e.mag_residual_uT;
      out << YAML::Key << "mag_coverage" << YAML::Value << e.mag_coverage;
    }
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  return write_file_atomically(path, std::string(out.c_str()) + "\n");
}

StoredCalibration load_sensor_calibration_file(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(path + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!root.IsMap()) throw std::runtime_error(path + ":1: expected a map with hard_iron_uT and soft_iron");
  YAML::Node node = YAML::Clone(root);
  node["key"] = "imported";
  StoredCalibration e = parse_entry(node, path);
  if (!fusion::is_usable(e.calibration))
    throw std::runtime_error(path + ": calibration is not usable (non-finite or singular matrix)");
  return e;
}

}  // namespace imu::daemon
