// The figures an operator judges a calibration fit by, as JSON: one definition shared by the
// daemon's live calibration session (its progress and result over the control socket) and
// `imuctl calibrate --input` (its summary line), so both say the same thing with the same keys.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "fusion/accel_calibration.hpp"
#include "fusion/gyro_bias_calibration.hpp"
#include "fusion/mag_calibration.hpp"
#include "fusion/types.hpp"

namespace imu::daemon {

nlohmann::json json_vec(const fusion::Vec3& v);
nlohmann::json json_mat(const fusion::Mat3& m);  // a list of three rows

// "a; b; c" (fusion's describe_missing_* text) as ["a", "b", "c"]; "(none)" or "" as [].
std::vector<std::string> split_list(const std::string& text);

// Always: status and the amount of data (still samples / poses and faces / coverage);
// when the fit succeeded, also the result and its residuals and uncertainties.
nlohmann::json gyro_fit_quality(const fusion::GyroBiasEstimate& estimate);
nlohmann::json accel_fit_quality(const fusion::AccelFitResult& fit);
nlohmann::json mag_fit_quality(const fusion::MagFitResult& fit);

}  // namespace imu::daemon
