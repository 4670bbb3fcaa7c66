// Known-answer tests of the magnetometer calibration: planted hard and soft iron recovered
// from a simulated tumble and checked on a second, independent recording; LM against the
// algebraic fit; refusal of one-axis data; the incremental collector.
#include "fusion/mag_calibration.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "fusion/rotation.hpp"
#include "tests/support/random_draws.hpp"

namespace imu::fusion {
namespace {

constexpr double kFieldNorm_uT = 50.0;
constexpr double kInclination_deg = 40.0;  // Honduras-like dip

// The Earth's field in ENU: north and dipping down.
Vec3 world_field_uT() {
  const double inc = deg_to_rad(kInclination_deg);
  return kFieldNorm_uT * Vec3(0.0, std::cos(inc), -std::sin(inc));
}

Quat random_quaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Quat q = imu::test::draw_quat(n, rng);
  q.normalize();
  return q;
}

// A hand tumbling the board: body rates made of slow sinusoids with random frequencies and
// phases, integrated at 100 Hz. Returns the true field in sensor axes at each sample.
std::vector<Vec3> tumble_true_field(std::uint64_t seed, int samples) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> freq(0.04, 0.25);
  std::uniform_real_distribution<double> phase(0.0, 2.0 * kPi);
  double f[3][2];
  double p[3][2];
  for (int a = 0; a < 3; ++a) {
    for (int k = 0; k < 2; ++k) {
      f[a][k] = freq(rng);
      p[a][k] = phase(rng);
    }
  }
  Quat q_world_from_sensor = random_quaternion(rng);
  const Vec3 b_world = world_field_uT();
  const double dt = 0.01;
  std::vector<Vec3> out;
  out.reserve(static_cast<std::size_t>(samples));
  for (int i = 0; i < samples; ++i) {
    const double t = i * dt;
    Vec3 w;
    for (int a = 0; a < 3; ++a)
      w(a) = 1.0 * (std::sin(2 * kPi * f[a][0] * t + p[a][0]) + std::sin(2 * kPi * f[a][1] * t + p[a][1]));
    const double angle = w.norm() * dt;
    if (angle > 0.0) q_world_from_sensor = q_world_from_sensor * Quat(Eigen::AngleAxisd(angle, w.normalized()));
    q_world_from_sensor.normalize();
    out.push_back(q_world_from_sensor.conjugate() * b_world);
  }
  return out;
}

// Board flat, turned about one sensor axis only (a full turn and a bit).
std::vector<Vec3> single_axis_true_field(const Vec3& axis, int samples) {
  const Vec3 b_world = world_field_uT();
  std::vector<Vec3> out;
  for (int i = 0; i < samples; ++i) {
    const double angle = 2.4 * kPi * i / samples;
    const Quat q(Eigen::AngleAxisd(angle, axis));
    out.push_back(q.conjugate() * b_world);
  }
  return out;
}

struct Distortion {
  Mat3 D = Mat3::Identity();  // raw = D * true + b
  Vec3 b_uT = Vec3::Zero();
};

// Symmetric soft iron I + E with eigenvalues of E within +-soft, hard iron per axis +-hard.
Distortion random_distortion(std::uint64_t seed, double hard_uT, double soft) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Mat3 Q = random_quaternion(rng).toRotationMatrix();
  const Vec3 e = soft * imu::test::draw_vec3(u, rng);
  Distortion d;
  d.D = Q * (Vec3::Ones() + e).asDiagonal() * Q.transpose();
  d.b_uT = hard_uT * imu::test::draw_vec3(u, rng);
  return d;
}

std::vector<Vec3> distort(const std::vector<Vec3>& truth, const Distortion& d, double noise_uT, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, noise_uT);
  std::vector<Vec3> raw;
  raw.reserve(truth.size());
  for (const Vec3& m : truth) raw.push_back(d.D * m + d.b_uT + imu::test::draw_vec3(n, rng));
  return raw;
}

struct Accuracy {
  double direction_rms_deg = 0.0;
  double norm_spread = 0.0;  // std / mean of |m_cal|
};

Accuracy evaluate(const MagFitResult& fit, const std::vector<Vec3>& truth, const std::vector<Vec3>& raw) {
  Accuracy a;
  double ss = 0.0;
  double sum = 0.0;
  double sum2 = 0.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Vec3 cal = fit.soft_iron * (raw[i] - fit.hard_iron_uT);
    const double ang = std::atan2(cal.cross(truth[i]).norm(), cal.dot(truth[i]));
    ss += ang * ang;
    sum += cal.norm();
    sum2 += cal.squaredNorm();
  }
  const double n = static_cast<double>(truth.size());
  a.direction_rms_deg = rad_to_deg(std::sqrt(ss / n));
  const double mean = sum / n;
  a.norm_spread = std::sqrt(std::max(sum2 / n - mean * mean, 0.0)) / mean;
  return a;
}

TEST(MagCoverage, RegionsPartitionTheSphere) {
  for (int i = 0; i < kCoverageRegions; ++i) {
    const Vec3 d = coverage_region_direction(i);
    EXPECT_NEAR(d.norm(), 1.0, 1e-12);
    EXPECT_EQ(coverage_region_of(d), i);
    EXPECT_EQ(coverage_region_of(7.0 * d), i);  // scale does not matter
  }
  // Every direction lies close to its region's centre: 32 equal cells would have a radius of
  // ~21 deg; these Voronoi cells reach 32.6 deg at their corners (the middle of an
  // icosahedron edge's neighbourhood). More would mean a hole in the partition.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  double worst_deg = 0.0;
  for (int k = 0; k < 20000; ++k) {
    const Vec3 v = imu::test::draw_vec3(n, rng).normalized();
    const Vec3 c = coverage_region_direction(coverage_region_of(v));
    worst_deg = std::max(worst_deg, rad_to_deg(std::acos(std::clamp(v.dot(c), -1.0, 1.0))));
  }
  EXPECT_LT(worst_deg, 33.0);
  EXPECT_EQ(describe_direction(Vec3::UnitZ()), "+z");
  EXPECT_EQ(describe_direction(-Vec3::UnitX()), "-x");
  EXPECT_EQ(describe_direction(Vec3(1.0, 0.0, -1.0)), "+x 45 deg towards -z");
}

TEST(MagCalibration, RecoversPlantedIronOnAnIndependentRecording) {
  double worst_dir = 0.0;
  double worst_spread = 0.0;
  double worst_noisy_dir = 0.0;
  for (std::uint64_t trial = 0; trial < 6; ++trial) {
    const Distortion d = random_distortion(100 + trial, 60.0, 0.15);
    const std::vector<Vec3> truth1 = tumble_true_field(200 + trial, 3000);
    const std::vector<Vec3> raw1 = distort(truth1, d, 0.6, 300 + trial);

    const auto t0 = std::chrono::steady_clock::now();
    const MagFitResult fit = fit_mag_calibration(raw1);
    const auto t1 = std::chrono::steady_clock::now();
    ASSERT_TRUE(fit.ok()) << fit.message;

    // A second recording: another tumble, other noise, same board.
    const std::vector<Vec3> truth2 = tumble_true_field(400 + trial, 3000);
    const std::vector<Vec3> clean2 = distort(truth2, d, 0.0, 0);
    const std::vector<Vec3> noisy2 = distort(truth2, d, 0.6, 500 + trial);
    const Accuracy clean = evaluate(fit, truth2, clean2);
    const Accuracy noisy = evaluate(fit, truth2, noisy2);

    EXPECT_LT(clean.direction_rms_deg, 0.7) << "trial " << trial;
    EXPECT_LT(clean.norm_spread, 0.012) << "trial " << trial;
    // The planted parameters themselves: the centre to a fraction of the noise, and
    // soft_iron * D a multiple of the identity (the symmetric distortion fully undone).
    EXPECT_LT((fit.hard_iron_uT - d.b_uT).norm(), 0.3) << "trial " << trial;
    const Mat3 AD = fit.soft_iron * d.D;
    const double c = std::cbrt(AD.determinant());
    EXPECT_LT((AD / c - Mat3::Identity()).norm(), 0.005) << "trial " << trial;
    EXPECT_NEAR(fit.soft_iron.determinant(), 1.0, 1e-9);
    EXPECT_LT((fit.soft_iron - fit.soft_iron.transpose()).norm(), 1e-12);
    // Residual close to the radial noise, coverage complete.
    EXPECT_NEAR(fit.residual_uT, 0.6, 0.1) << "trial " << trial;
    EXPECT_GE(fit.coverage.fraction, 0.9);

    worst_dir = std::max(worst_dir, clean.direction_rms_deg);
    worst_spread = std::max(worst_spread, clean.norm_spread);
    worst_noisy_dir = std::max(worst_noisy_dir, noisy.direction_rms_deg);
    std::printf(
        "trial %d: |b| %.1f uT, dir RMS %.3f deg (noisy %.3f), spread %.3f %% (noisy %.3f %%), "
        "residual %.3f uT (algebraic %.3f), hard-iron err %.3f uT, LM %d it, fit %.1f ms\n",
        static_cast<int>(trial), d.b_uT.norm(), clean.direction_rms_deg, noisy.direction_rms_deg,
        100 * clean.norm_spread, 100 * noisy.norm_spread, fit.residual_uT, fit.algebraic_residual_uT,
        (fit.hard_iron_uT - d.b_uT).norm(), fit.lm_iterations,
        std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  RecordProperty("worst_direction_rms_deg", std::to_string(worst_dir));
  RecordProperty("worst_norm_spread_percent", std::to_string(100 * worst_spread));
  RecordProperty("worst_noisy_direction_rms_deg", std::to_string(worst_noisy_dir));
}

TEST(MagCalibration, LevenbergMarquardtImprovesOnTheAlgebraicFit) {
  for (const double noise : {0.6, 2.0}) {
    const Distortion d = random_distortion(7, 60.0, 0.15);
    const std::vector<Vec3> truth = tumble_true_field(8, 3000);
    const std::vector<Vec3> raw = distort(truth, d, noise, 9);
    const MagFitResult alg = fit_ellipsoid_algebraic(raw);
    ASSERT_TRUE(alg.ok()) << alg.message;
    const MagFitResult lm = refine_mag_calibration(raw, alg);
    ASSERT_TRUE(lm.ok()) << lm.message;
    EXPECT_TRUE(lm.lm_converged);
    EXPECT_LT(lm.lm_iterations, 30);
    EXPECT_LT(lm.residual_uT, alg.residual_uT) << "noise " << noise;
    // The algebraic fit's noise bias (a radius error ~ noise^2 / R) shrinks too.
    const std::vector<Vec3> truth2 = tumble_true_field(10, 3000);
    const std::vector<Vec3> clean2 = distort(truth2, d, 0.0, 0);
    const Accuracy acc_alg = evaluate(alg, truth2, clean2);
    const Accuracy acc_lm = evaluate(lm, truth2, clean2);
    EXPECT_LE(acc_lm.norm_spread, acc_alg.norm_spread * 1.05) << "noise " << noise;
    std::printf("noise %.1f uT: residual algebraic %.4f -> LM %.4f uT, spread %.4f %% -> %.4f %%\n", noise,
                alg.residual_uT, lm.residual_uT, 100 * acc_alg.norm_spread, 100 * acc_lm.norm_spread);

    // Converges to the same minimum from a crude start (min/max centre, no soft iron).
    Vec3 lo = raw.front(), hi = raw.front();
    for (const Vec3& v : raw) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    MagFitResult crude;
    crude.hard_iron_uT = 0.5 * (lo + hi);
    crude.soft_iron = Mat3::Identity();
    crude.field_norm_uT = 0.0;  // let the refinement take the mean radius
    const MagFitResult from_crude = refine_mag_calibration(raw, crude);
    ASSERT_TRUE(from_crude.ok());
    EXPECT_LT((from_crude.hard_iron_uT - lm.hard_iron_uT).norm(), 1e-4);
    EXPECT_LT((from_crude.soft_iron - lm.soft_iron).norm(), 1e-6);
  }
}

TEST(MagCalibration, NoiseFreeDataIsFitExactly) {
  const Distortion d = random_distortion(11, 60.0, 0.15);
  const std::vector<Vec3> truth = tumble_true_field(12, 2000);
  const std::vector<Vec3> raw = distort(truth, d, 0.0, 0);
  const MagFitResult alg = fit_ellipsoid_algebraic(raw);
  ASSERT_TRUE(alg.ok());
  EXPECT_LT((alg.hard_iron_uT - d.b_uT).norm(), 1e-6);
  EXPECT_LT(alg.residual_uT, 1e-6);
  const MagFitResult fit = fit_mag_calibration(raw);
  ASSERT_TRUE(fit.ok()) << fit.message;
  // R is the geometric-mean radius: 50 * det(D)^(1/3).
  EXPECT_NEAR(fit.field_norm_uT, kFieldNorm_uT * std::cbrt(d.D.determinant()), 1e-6);
  EXPECT_LT((fit.soft_iron - std::cbrt(d.D.determinant()) * d.D.inverse()).norm(), 1e-7);
}

TEST(MagCalibration, RefusesRotationAboutOneAxisAndNamesTheMissingDirections) {
  const Distortion d = random_distortion(13, 40.0, 0.1);
  // Board flat on a table, turned about its vertical (+z) axis: the field keeps its -z
  // component, so field directions near +z (and -z itself) are never seen.
  const std::vector<Vec3> raw = distort(single_axis_true_field(Vec3::UnitZ(), 2000), d, 0.6, 14);
  const MagFitResult fit = fit_mag_calibration(raw);
  EXPECT_EQ(fit.status, MagFitStatus::kInsufficientCoverage);
  EXPECT_NE(fit.message.find("one axis"), std::string::npos) << fit.message;
  EXPECT_NE(fit.message.find("+z"), std::string::npos) << fit.message;
  EXPECT_NE(fit.message.find("-z"), std::string::npos) << fit.message;
  EXPECT_LT(fit.coverage.out_of_plane_spread, 0.05);
  // The axis the board turned about, named from the data alone (raw axes are distorted by
  // ~10 %, so within a few degrees of z).
  EXPECT_GT(std::abs(fit.coverage.thinnest_axis.z()), 0.95);
  std::printf("refusal: %s\n", fit.message.c_str());

  // Same about x.
  const std::vector<Vec3> raw_x = distort(single_axis_true_field(Vec3::UnitX(), 2000), d, 0.6, 15);
  const MagFitResult fit_x = fit_mag_calibration(raw_x);
  EXPECT_EQ(fit_x.status, MagFitStatus::kInsufficientCoverage);
  EXPECT_GT(std::abs(fit_x.coverage.thinnest_axis.x()), 0.95);
  EXPECT_NE(fit_x.message.find("+x"), std::string::npos) << fit_x.message;
}

TEST(MagCalibration, RefusesTooFewSamplesAndHalfASphere) {
  const Distortion d = random_distortion(16, 30.0, 0.1);
  const std::vector<Vec3> truth = tumble_true_field(17, 3000);
  const std::vector<Vec3> raw = distort(truth, d, 0.6, 18);
  const MagFitResult few = fit_mag_calibration(std::span<const Vec3>(raw.data(), 50));
  EXPECT_EQ(few.status, MagFitStatus::kTooFewSamples);
  EXPECT_NE(few.message.find("50"), std::string::npos);

  // Only the field directions with a positive x component (the board never turned its -x
  // side towards the field): about half the regions, all named on the -x side.
  std::vector<Vec3> half;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (truth[i].x() > 0.25 * kFieldNorm_uT) half.push_back(raw[i]);
  }
  MagFitParams strict;
  strict.min_coverage = 0.6;
  const MagFitResult hemi = fit_mag_calibration(half, strict);
  EXPECT_EQ(hemi.status, MagFitStatus::kInsufficientCoverage) << hemi.message;
  EXPECT_NE(hemi.message.find("-x"), std::string::npos) << hemi.message;
  EXPECT_EQ(hemi.message.find("; +x;"), std::string::npos) << hemi.message;
}

TEST(MagCalibration, ThesisThreeTurnsAreEnoughButTwoAreNot) {
  const Distortion d = random_distortion(19, 50.0, 0.12);
  // The thesis procedure: flat, turn about x, then y, then z.
  std::vector<Vec3> truth;
  for (int a = 0; a < 3; ++a) {
    const Vec3 axis = Vec3::Unit(a);
    const std::vector<Vec3> ring = single_axis_true_field(axis, 800);
    truth.insert(truth.end(), ring.begin(), ring.end());
  }
  const std::vector<Vec3> raw3 = distort(truth, d, 0.6, 20);
  const MagFitResult three = fit_mag_calibration(raw3);
  std::printf("three turns: %s coverage %.2f spread %.3f sigma %.4f cond %.3g %s\n", to_string(three.status),
              three.coverage.fraction, three.coverage.out_of_plane_spread, three.soft_iron_sigma,
              three.condition_number, three.message.c_str());
  ASSERT_TRUE(three.ok()) << three.message;
  const Accuracy acc = evaluate(three, tumble_true_field(21, 3000), distort(tumble_true_field(21, 3000), d, 0.0, 0));
  EXPECT_LT(acc.direction_rms_deg, 1.0);

  // Two turns leave a quadric family through both circles: the shape is undetermined.
  const std::vector<Vec3> two(raw3.begin(), raw3.begin() + 1600);
  const MagFitResult fit2 = fit_mag_calibration(two);
  std::printf("two turns: %s coverage %.2f spread %.3f sigma %.4f cond %.3g\n", to_string(fit2.status),
              fit2.coverage.fraction, fit2.coverage.out_of_plane_spread, fit2.soft_iron_sigma, fit2.condition_number);
  EXPECT_FALSE(fit2.ok());
  EXPECT_FALSE(fit2.message.empty());
}

TEST(MagCalibration, RejectsSpikesAndImplausibleShapes) {
  const Distortion d = random_distortion(22, 60.0, 0.15);
  const std::vector<Vec3> truth = tumble_true_field(23, 3000);
  std::vector<Vec3> raw = distort(truth, d, 0.6, 24);
  std::mt19937_64 rng(25);
  std::uniform_int_distribution<std::size_t> pick(0, raw.size() - 1);
  for (int k = 0; k < 30; ++k) raw[pick(rng)] += Vec3(150.0, -120.0, 90.0);  // 1 % spikes
  const MagFitResult fit = fit_mag_calibration(raw);
  ASSERT_TRUE(fit.ok()) << fit.message;
  EXPECT_GE(fit.outliers_rejected, 25U);
  EXPECT_LT((fit.hard_iron_uT - d.b_uT).norm(), 0.5);
  const std::vector<Vec3> truth2 = tumble_true_field(26, 3000);
  EXPECT_LT(evaluate(fit, truth2, distort(truth2, d, 0.0, 0)).direction_rms_deg, 0.7);

  // A 3:1 ellipsoid is not board iron.
  Distortion squash;
  squash.D = Vec3(1.5, 1.0, 0.5).asDiagonal();
  const MagFitResult bad = fit_mag_calibration(distort(truth, squash, 0.6, 27));
  EXPECT_EQ(bad.status, MagFitStatus::kImplausible) << bad.message;
}

TEST(MagCalibration, NonSymmetricDistortionIsRecoveredUpToItsRotation) {
  // D = Q P (polar form): a symmetric soft iron can undo P only; norms become constant but
  // directions stay rotated by Q. This is the ambiguity the contract's symmetric form keeps.
  Distortion d = random_distortion(28, 40.0, 0.1);
  const Mat3 Q = Eigen::AngleAxisd(deg_to_rad(5.0), Vec3(1, 2, 3).normalized()).toRotationMatrix();
  d.D = Q * d.D;
  const std::vector<Vec3> truth = tumble_true_field(29, 3000);
  const MagFitResult fit = fit_mag_calibration(distort(truth, d, 0.3, 30));
  ASSERT_TRUE(fit.ok()) << fit.message;
  const Accuracy acc = evaluate(fit, truth, distort(truth, d, 0.0, 0));
  EXPECT_LT(acc.norm_spread, 0.003);
  // The raw ellipsoid is Q S^-2 Q^T, so the symmetric fit is c Q S^-1 Q^T and
  // soft_iron * D = c Q: the rotation is left exactly, nothing else.
  const Mat3 AD = fit.soft_iron * d.D;
  EXPECT_LT((AD / std::cbrt(AD.determinant()) - Q).norm(), 0.005);
  EXPECT_GT(acc.direction_rms_deg, 3.0);  // 5 deg about one axis: 5 sqrt(2/3) RMS over a sphere
}

TEST(MagCollector, ProgressCoverageAndBoundedBuffer) {
  MagCollectorParams params;
  params.capacity = 1500;
  MagCalibrationCollector collector(params);
  ASSERT_EQ(collector.capacity(), 1500U);
  EXPECT_DOUBLE_EQ(collector.progress_percent(), 0.0);

  const Distortion d = random_distortion(31, 60.0, 0.15);
  // A still board adds one sample and nothing more.
  const std::vector<Vec3> still = distort(std::vector<Vec3>(200, world_field_uT()), d, 0.05, 32);
  for (const Vec3& m : still) collector.add(m);
  EXPECT_EQ(collector.size(), 1U);
  EXPECT_EQ(collector.offered(), 200U);

  // Turning about z first: progress stalls below 100 %, not ready, the fit refuses.
  for (const Vec3& m : distort(single_axis_true_field(Vec3::UnitZ(), 3000), d, 0.6, 33)) collector.add(m);
  const double after_ring = collector.progress_percent();
  EXPECT_FALSE(collector.ready());
  EXPECT_LT(after_ring, 90.0);
  EXPECT_FALSE(collector.fit().ok());

  // Then a tumble, longer than the buffer: replacement keeps the buffer bounded and shifts it
  // towards the new directions until the sphere is covered.
  const std::vector<Vec3> truth = tumble_true_field(34, 6000);
  const std::vector<Vec3> raw = distort(truth, d, 0.6, 35);
  double last_progress = after_ring;
  bool reached = false;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    collector.add(raw[i]);
    ASSERT_LE(collector.size(), collector.capacity());
    if (i % 500 == 499) {
      const double p = collector.progress_percent();
      EXPECT_GE(p, last_progress - 5.0);  // coverage never collapses
      last_progress = p;
      if (collector.ready()) reached = true;
    }
  }
  EXPECT_TRUE(reached);
  EXPECT_TRUE(collector.full());
  EXPECT_DOUBLE_EQ(collector.progress_percent(), 100.0);
  const MagFitResult fit = collector.fit();
  ASSERT_TRUE(fit.ok()) << fit.message;
  const std::vector<Vec3> truth2 = tumble_true_field(36, 3000);
  EXPECT_LT(evaluate(fit, truth2, distort(truth2, d, 0.0, 0)).direction_rms_deg, 0.7);

  // The batch fit over the same buffer gives the same answer.
  const MagFitResult batch = fit_mag_calibration(collector.samples());
  EXPECT_LT((batch.hard_iron_uT - fit.hard_iron_uT).norm(), 1e-12);

  // A fitted reference sharpens coverage; reset empties everything.
  collector.set_reference(fit.hard_iron_uT, fit.soft_iron);
  EXPECT_EQ(collector.coverage().hit_mask, fit.coverage.hit_mask);
  EXPECT_GE(collector.coverage().fraction, 0.8);
  collector.reset();
  EXPECT_EQ(collector.size(), 0U);
  EXPECT_DOUBLE_EQ(collector.progress_percent(), 0.0);
}

}  // namespace
}  // namespace imu::fusion
