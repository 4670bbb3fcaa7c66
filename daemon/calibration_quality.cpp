#include "daemon/calibration_quality.hpp"

namespace imu::daemon {

nlohmann::json json_vec(const fusion::Vec3& v) { return {v(0), v(1), v(2)}; }

nlohmann::json json_mat(const fusion::Mat3& m) {
  return {json_vec(m.row(0).transpose()), json_vec(m.row(1).transpose()), json_vec(m.row(2).transpose())};
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  if (text == "(none)" || text.empty()) return out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = text.find("; ", start);
    out.push_back(text.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) break;
    start = end + 2;
  }
  return out;
}

nlohmann::json gyro_fit_quality(const fusion::GyroBiasEstimate& e) {
  nlohmann::json q = {
      {"still_samples", e.still_samples}, {"total_samples", e.total_samples}, {"still_fraction", e.still_fraction}};
  if (!e.ready) return q;
  q["gyro_bias_radps"] = json_vec(e.bias_radps);
  q["gyro_std_radps"] = json_vec(e.std_radps);
  q["standard_error_radps"] = json_vec(e.standard_error_radps);
  return q;
}

nlohmann::json accel_fit_quality(const fusion::AccelFitResult& fit) {
  nlohmann::json q = {{"status", fusion::to_string(fit.status)},
                      {"poses", fit.poses},
                      {"distinct_orientations", fit.distinct_orientations},
                      {"faces_missing", split_list(fusion::describe_missing_faces(fit.faces_seen))}};
  if (!fit.ok()) return q;
  q["accel_bias_mps2"] = json_vec(fit.bias_mps2);
  q["accel_correction"] = json_mat(fit.correction);
  q["residual_mps2"] = fit.residual_mps2;
  q["max_abs_residual_mps2"] = fit.max_abs_residual_mps2;
  q["face_residual_deg"] = fit.face_residual_deg;
  q["condition_number"] = fit.condition_number;
  return q;
}

nlohmann::json mag_fit_quality(const fusion::MagFitResult& fit) {
  nlohmann::json q = {{"status", fusion::to_string(fit.status)},
                      {"samples", fit.samples},
                      {"coverage", fit.coverage.fraction},
                      {"regions_hit", fit.coverage.regions_hit},
                      {"regions", fusion::kCoverageRegions}};
  if (!fit.ok()) return q;
  q["hard_iron_uT"] = json_vec(fit.hard_iron_uT);
  q["soft_iron"] = json_mat(fit.soft_iron);
  q["residual_uT"] = fit.residual_uT;
  q["algebraic_residual_uT"] = fit.algebraic_residual_uT;
  q["max_abs_residual_uT"] = fit.max_abs_residual_uT;
  q["field_norm_uT"] = fit.field_norm_uT;
  q["hard_iron_sigma_uT"] = fit.hard_iron_sigma_uT;
  q["soft_iron_sigma"] = fit.soft_iron_sigma;
  q["outliers_rejected"] = fit.outliers_rejected;
  return q;
}

}  // namespace imu::daemon
