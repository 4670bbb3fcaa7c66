// Accelerometer calibration from static poses: a planted bias (+-0.3 m/s^2), scale (+-3 %)
// and misalignment (+-1 deg) come back from six noisy face poses; the stream collector finds
// the poses and names the missing faces; too few orientations are refused.
//
// Tolerances, from the generator's own noise: a pose mean of N = 300 samples carries
// sigma_m = 0.077 / sqrt(300) = 0.0044 m/s^2 per axis. A bias is found from the two opposite
// faces of its axis: sigma = sigma_m / sqrt(2) = 0.0031 m/s^2 -> tolerance 0.02 (6.4 sigma).
// A scale: sigma = sigma_m / (sqrt(2) g) = 3.2e-4 -> tolerance 2e-3 (6 sigma). A misalignment
// term is set by the cross-axis reading on two faces, dominated by how squarely each face
// rests (planted 0.1 deg per axis): sigma ~ 0.1 deg / sqrt(2) = 0.07 deg -> tolerance
// 0.3 deg = 5.2e-3 rad (4 sigma).
#include "fusion/accel_calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "fusion/rotation.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kAccelSigma_mps2;
using test::kG;
using test::kGyroSigma_radps;
constexpr double kBiasTol_mps2 = 0.02;
constexpr double kScaleTol = 2e-3;
constexpr double kMisalignTol_rad = 5.2e-3;

struct Sensor {
  Mat3 D = Mat3::Identity();  // raw = D * true + b
  Vec3 b = Vec3::Zero();
  Mat3 true_correction() const { return D.inverse(); }
};

Sensor random_sensor(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Sensor s;
  s.b = 0.3 * Vec3(u(rng), u(rng), u(rng));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      s.D(i, j) = (i == j) ? 1.0 + 0.03 * u(rng) : deg_to_rad(1.0) * u(rng);
    }
  }
  return s;
}

// Gravity direction (sensor axes) of a face pose, tilted by the imperfect resting.
Vec3 tilted_up(int face, double tilt_sigma_deg, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, deg_to_rad(tilt_sigma_deg));
  const Vec3 small(n(rng), n(rng), n(rng));
  return Eigen::AngleAxisd(small.norm(), small.norm() > 0 ? small.normalized() : Vec3::UnitX()) * face_up_axis(face);
}

StaticPose make_pose(const Sensor& s, const Vec3& up, int samples, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, kAccelSigma_mps2);
  SampleStatistics st;
  for (int i = 0; i < samples; ++i) {
    ImuSample x;
    x.accel_mps2 = s.D * (kG * up) + s.b + Vec3(n(rng), n(rng), n(rng));
    x.has_accel = true;
    st.add(x);
  }
  StaticPose p;
  p.accel_mean_mps2 = st.accel_mean_mps2;
  p.accel_std_mps2 = st.accel_std_mps2();
  p.samples = st.accel_samples;
  p.face = face_of(p.accel_mean_mps2, 15.0);
  return p;
}

void expect_recovered(const AccelFitResult& fit, const Sensor& s, const std::string& what) {
  ASSERT_TRUE(fit.ok()) << what << ": " << fit.message;
  const Mat3 C = s.true_correction();
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(fit.bias_mps2(i), s.b(i), kBiasTol_mps2) << what << " bias " << i;
    for (int j = 0; j < 3; ++j) {
      const double tol = (i == j) ? kScaleTol : kMisalignTol_rad;
      EXPECT_NEAR(fit.correction(i, j), C(i, j), tol) << what << " C(" << i << "," << j << ")";
    }
  }
}

TEST(AccelCalibration, RecoversPlantedBiasScaleAndMisalignmentFromSixPoses) {
  double worst_bias = 0.0, worst_scale = 0.0, worst_mis = 0.0;
  for (std::uint64_t trial = 0; trial < 10; ++trial) {
    std::mt19937_64 rng(500 + trial);
    const Sensor s = random_sensor(rng);
    std::vector<StaticPose> poses;
    for (int f = 0; f < kAccelFaces; ++f) poses.push_back(make_pose(s, tilted_up(f, 0.1, rng), 300, rng));
    const AccelFitResult fit = fit_accel_calibration(poses);
    expect_recovered(fit, s, "trial " + std::to_string(trial));
    EXPECT_TRUE(fit.lm_converged);
    EXPECT_LT(fit.residual_mps2, 0.01);
    EXPECT_EQ(fit.faces_seen, kAllFaces);
    const Mat3 E = fit.correction - s.true_correction();
    worst_bias = std::max(worst_bias, (fit.bias_mps2 - s.b).cwiseAbs().maxCoeff());
    worst_scale = std::max(worst_scale, E.diagonal().cwiseAbs().maxCoeff());
    worst_mis = std::max(worst_mis, (E - Mat3(E.diagonal().asDiagonal())).cwiseAbs().maxCoeff());

    // Gravity norm on fresh random orientations comes out right, to what the misalignment
    // tolerance allows (g * 5.2e-3 = 0.05 m/s^2 between two axes).
    std::normal_distribution<double> n(0.0, 1.0);
    for (int k = 0; k < 20; ++k) {
      const Vec3 up = Vec3(n(rng), n(rng), n(rng)).normalized();
      const Vec3 a_cal = fit.correction * (s.D * (kG * up) + s.b - fit.bias_mps2);
      EXPECT_NEAR(a_cal.norm(), kG, 0.05);
    }
  }
  std::printf(
      "six poses, 10 trials: worst bias err %.4f m/s^2, scale err %.5f, misalignment err "
      "%.4f deg\n",
      worst_bias, worst_scale, rad_to_deg(worst_mis));
}

TEST(AccelCalibration, ExtraTiltedPosesAreUsed) {
  std::mt19937_64 rng(77);
  const Sensor s = random_sensor(rng);
  std::vector<StaticPose> poses;
  for (int f = 0; f < kAccelFaces; ++f) poses.push_back(make_pose(s, tilted_up(f, 0.1, rng), 300, rng));
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 12; ++k) {
    Vec3 up = Vec3(n(rng), n(rng), n(rng)).normalized();
    if (face_of(up, 15.0) >= 0) up = (up + Vec3(0.6, -0.5, 0.4)).normalized();  // keep them tilted
    poses.push_back(make_pose(s, up, 300, rng));
  }
  const AccelFitResult fit = fit_accel_calibration(poses);
  expect_recovered(fit, s, "faces + tilted");
  EXPECT_EQ(fit.poses, 18);
  EXPECT_GT(fit.distinct_orientations, 6);
  EXPECT_LT(fit.residual_mps2, 0.01);
}

// A recording: the board rests on each listed face for 3 s and is turned to the next in 1.5 s.
std::vector<ImuSample> face_tour(const Sensor& s, const std::vector<int>& faces, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<ImuSample> out;
  double t = 0.0;
  auto emit = [&](const Vec3& up, const Vec3& rate) {
    ImuSample x;
    x.t_s = t;
    t += 0.01;
    x.accel_mps2 = s.D * (kG * up) + s.b + kAccelSigma_mps2 * Vec3(n(rng), n(rng), n(rng));
    x.gyro_radps = rate + kGyroSigma_radps * Vec3(n(rng), n(rng), n(rng));
    x.has_accel = x.has_gyro = true;
    out.push_back(x);
  };
  for (std::size_t k = 0; k < faces.size(); ++k) {
    const Vec3 up = tilted_up(faces[k], 0.1, rng);
    for (int i = 0; i < 300; ++i) emit(up, Vec3::Zero());
    if (k + 1 == faces.size()) break;
    const Vec3 next = tilted_up(faces[k + 1], 0.1, rng);
    Vec3 axis = up.cross(next);
    if (axis.norm() < 1e-6) axis = up.unitOrthogonal();
    axis.normalize();
    const double total = std::atan2(up.cross(next).norm(), up.dot(next));
    const int steps = 150;
    for (int i = 0; i < steps; ++i) {
      const double x = (i + 0.5) / steps;
      const double angle = total * (x - std::sin(2 * kPi * x) / (2 * kPi));  // smooth start/stop
      const double rate = total * (1 - std::cos(2 * kPi * x)) / (steps * 0.01);
      emit(Eigen::AngleAxisd(angle, axis) * up, -rate * axis);
    }
  }
  return out;
}

TEST(AccelPoseCollector, FindsTheSixFacesInAStreamAndFits) {
  std::mt19937_64 rng(91);
  const Sensor s = random_sensor(rng);
  AccelPoseCollector collector;
  EXPECT_EQ(collector.faces_missing(), kAllFaces);
  for (const ImuSample& x : face_tour(s, {4, 0, 2, 1, 3, 5}, rng)) collector.add(x);
  collector.finish();
  EXPECT_EQ(collector.poses().size(), 6U);
  EXPECT_EQ(collector.faces_seen(), kAllFaces);
  EXPECT_EQ(collector.faces_missing(), 0);
  EXPECT_DOUBLE_EQ(collector.progress(), 1.0);
  EXPECT_EQ(collector.distinct_orientations(), 6);
  for (const StaticPose& p : collector.poses()) EXPECT_GE(p.samples, 200);
  const AccelFitResult fit = fit_accel_calibration(collector.poses());
  expect_recovered(fit, s, "stream");
}

TEST(AccelPoseCollector, NamesTheMissingFacesAndTheFitRefuses) {
  std::mt19937_64 rng(92);
  const Sensor s = random_sensor(rng);
  AccelPoseCollector collector;
  for (const ImuSample& x : face_tour(s, {0, 1, 2, 5}, rng)) collector.add(x);
  collector.finish();
  const FaceMask missing = collector.faces_missing();
  EXPECT_EQ(missing, (1U << 3) | (1U << 4));  // -y up, +z up
  EXPECT_DOUBLE_EQ(collector.progress(), 4.0 / 6.0);
  const std::string names = describe_missing_faces(collector.faces_seen());
  EXPECT_NE(names.find("-y up"), std::string::npos) << names;
  EXPECT_NE(names.find("+z up"), std::string::npos) << names;
  EXPECT_EQ(names.find("+x up"), std::string::npos) << names;

  const AccelFitResult fit = fit_accel_calibration(collector.poses());
  EXPECT_EQ(fit.status, AccelFitStatus::kMissingFaces);
  EXPECT_NE(fit.message.find("-y up"), std::string::npos) << fit.message;
  EXPECT_NE(fit.message.find("+z up"), std::string::npos) << fit.message;
  EXPECT_EQ(fit.message.find("-z up"), std::string::npos) << fit.message;
}

TEST(AccelCalibration, RefusesTooFewDistinctOrientations) {
  std::mt19937_64 rng(93);
  const Sensor s = random_sensor(rng);
  // Six poses, but on three faces only (each twice).
  std::vector<StaticPose> poses;
  for (int f : {0, 0, 2, 2, 4, 4}) poses.push_back(make_pose(s, tilted_up(f, 0.1, rng), 300, rng));
  AccelFitResult fit = fit_accel_calibration(poses);
  EXPECT_EQ(fit.status, AccelFitStatus::kMissingFaces);
  EXPECT_EQ(fit.distinct_orientations, 3);
  EXPECT_NE(fit.message.find("-x up"), std::string::npos);
  EXPECT_FALSE(fit_accel_calibration({}).ok());

  // All six faces, but the caller wants more orientations.
  poses.clear();
  for (int f = 0; f < kAccelFaces; ++f) poses.push_back(make_pose(s, tilted_up(f, 0.1, rng), 300, rng));
  AccelCalibrationParams params;
  params.min_distinct_orientations = 9;
  fit = fit_accel_calibration(poses, params);
  EXPECT_EQ(fit.status, AccelFitStatus::kTooFewOrientations);
  EXPECT_NE(fit.message.find("6 distinct"), std::string::npos) << fit.message;
}

TEST(AccelCalibration, RefusesPosesThatDisagreeWithGravity) {
  std::mt19937_64 rng(94);
  const Sensor s = random_sensor(rng);
  std::vector<StaticPose> poses;
  for (int f = 0; f < kAccelFaces; ++f) poses.push_back(make_pose(s, tilted_up(f, 0.1, rng), 300, rng));
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 12; ++k) {
    Vec3 up = Vec3(n(rng), n(rng), n(rng)).normalized();
    if (face_of(up, 15.0) >= 0) up = (up + Vec3(0.6, -0.5, 0.4)).normalized();
    poses.push_back(make_pose(s, up, 300, rng));
  }
  ASSERT_TRUE(fit_accel_calibration(poses).ok());
  // One more pose taken while the board was being pushed (5 % extra specific force).
  StaticPose pushed = make_pose(s, Vec3(1, 1, 1).normalized(), 300, rng);
  pushed.accel_mean_mps2 = s.D * (1.05 * kG * Vec3(1, 1, 1).normalized()) + s.b;
  poses.push_back(pushed);
  AccelFitResult fit = fit_accel_calibration(poses);
  EXPECT_EQ(fit.status, AccelFitStatus::kResidualTooLarge) << fit.message;
  EXPECT_EQ(fit.worst_pose, 18);
  EXPECT_NE(fit.message.find("pose 18"), std::string::npos) << fit.message;

  // Three pushed tilted poses and nothing else to check them against: the norm condition
  // alone could absorb them into C, but only by leaning the faces off their axes.
  poses.resize(6);
  const Vec3 dirs[] = {Vec3(1, 1, 1), Vec3(-1, 1, 1), Vec3(1, -1, 1)};
  for (const Vec3& dir : dirs) {
    StaticPose p = make_pose(s, dir.normalized(), 300, rng);
    p.accel_mean_mps2 = s.D * (1.05 * kG * dir.normalized()) + s.b;
    poses.push_back(p);
  }
  fit = fit_accel_calibration(poses);
  std::printf("absorbed case: residual %.4f, face residual %.2f deg: %s\n", fit.residual_mps2, fit.face_residual_deg,
              fit.message.c_str());
  EXPECT_EQ(fit.status, AccelFitStatus::kResidualTooLarge) << fit.message;
}

TEST(AccelCalibration, FaceClassification) {
  EXPECT_EQ(face_of(Vec3(9.8, 0, 0), 15.0), 0);
  EXPECT_EQ(face_of(Vec3(-9.8, 0.5, 0), 15.0), 1);
  EXPECT_EQ(face_of(Vec3(0, 0, -9.8), 15.0), 5);
  EXPECT_EQ(face_of(Vec3(7, 7, 0), 15.0), -1);
  EXPECT_EQ(face_of(Vec3::Zero(), 15.0), -1);
  for (int f = 0; f < kAccelFaces; ++f) EXPECT_EQ(face_of(9.8 * face_up_axis(f), 1.0), f);
  EXPECT_EQ(describe_missing_faces(kAllFaces), "(none)");
}

}  // namespace
}  // namespace imu::fusion
