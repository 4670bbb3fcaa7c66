// Gyro bias from still periods: a planted bias comes back with the statistics of a plain
// mean (error ~ sigma / sqrt(N)); motion, steady turns and accelerometer-only shaking are
// not taken for stillness.
#include "fusion/gyro_bias_calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "fusion/rotation.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kAccelSigma_mps2;  // MPU-9250 at 100 Hz
using test::kGyroSigma_radps;

struct Generator {
  std::mt19937_64 rng;
  std::normal_distribution<double> unit{0.0, 1.0};
  Vec3 bias_radps = Vec3::Zero();
  double t_s = 0.0;

  explicit Generator(std::uint64_t seed) : rng(seed) {}
  Vec3 noise(double sigma) { return sigma * Vec3(unit(rng), unit(rng), unit(rng)); }

  // A sample of a board turning at rate `true_rate` with gravity along `up` (sensor axes).
  ImuSample sample(const Vec3& true_rate, const Vec3& up) {
    ImuSample s;
    s.t_s = t_s;
    t_s += 0.01;
    s.gyro_radps = true_rate + bias_radps + noise(kGyroSigma_radps);
    s.accel_mps2 = kStandardGravity_mps2 * up.normalized() + noise(kAccelSigma_mps2);
    s.has_gyro = s.has_accel = true;
    return s;
  }
  ImuSample still() { return sample(Vec3::Zero(), Vec3::UnitZ()); }
  // Hand motion: turning about a tilted axis at a rate that surges between 0 and 0.6 rad/s
  // at 0.5 Hz (a net turn, so the motion has a non-zero mean rate).
  ImuSample moving() {
    const double w = 2.0 * kPi * 0.5;
    const double mean_rate = 0.3;
    const Vec3 axis = Vec3(1.0, 0.5, 0.2).normalized();
    const double angle = mean_rate * (t_s - std::cos(w * t_s) / w);
    const Vec3 rate = axis * mean_rate * (1.0 + std::sin(w * t_s));
    const Vec3 up = Eigen::AngleAxisd(-angle, axis) * Vec3::UnitZ();
    return sample(rate, up);
  }
};

TEST(GyroBias, PlantedBiasRecoveredWithTheStandardErrorOfTheMean) {
  // Over many independent still recordings the error, in units of sigma/sqrt(N), must have
  // unit RMS: the estimator is the efficient mean and reports its own uncertainty right.
  constexpr int kTrials = 150;
  constexpr int kSamples = 1000;
  double sum_sq_normalised = 0.0;
  int count = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    Generator gen(1000 + static_cast<std::uint64_t>(trial));
    std::uniform_real_distribution<double> b(-0.05, 0.05);  // +-3 deg/s
    gen.bias_radps = Vec3(b(gen.rng), b(gen.rng), b(gen.rng));
    GyroBiasCalibrator cal;
    for (int i = 0; i < kSamples; ++i) cal.add(gen.still());
    const GyroBiasEstimate e = cal.estimate();
    ASSERT_TRUE(e.ready);
    ASSERT_EQ(e.still_samples, kSamples);
    EXPECT_DOUBLE_EQ(e.still_fraction, 1.0);
    const double se = kGyroSigma_radps / std::sqrt(static_cast<double>(kSamples));
    for (int a = 0; a < 3; ++a) {
      const double z = (e.bias_radps(a) - gen.bias_radps(a)) / se;
      EXPECT_LT(std::abs(z), 4.5) << "trial " << trial << " axis " << a;
      sum_sq_normalised += z * z;
      ++count;
      EXPECT_NEAR(e.std_radps(a), kGyroSigma_radps, 0.1 * kGyroSigma_radps);
      EXPECT_NEAR(e.standard_error_radps(a), se, 0.1 * se);
    }
  }
  const double rms = std::sqrt(sum_sq_normalised / count);
  // 450 draws: the RMS of unit normals is 1 +- 0.033 (one sigma).
  EXPECT_NEAR(rms, 1.0, 0.12);
  RecordProperty("normalised_error_rms", std::to_string(rms));
}

TEST(GyroBias, MotionIsRejected) {
  Generator gen(7);
  gen.bias_radps = Vec3(0.02, -0.03, 0.01);
  GyroBiasCalibrator cal;
  for (int i = 0; i < 2000; ++i) cal.add(gen.moving());
  GyroBiasEstimate e = cal.estimate();
  EXPECT_EQ(e.still_samples, 0);
  EXPECT_FALSE(e.ready);
  EXPECT_DOUBLE_EQ(e.still_fraction, 0.0);
  EXPECT_EQ(e.total_samples, 2000);

  // Still 10 s, moving 10 s, still 10 s: only the still parts count, and the bias is as good
  // as from 20 s of stillness; the plain mean of everything would be off by the motion.
  Generator mix(8);
  mix.bias_radps = Vec3(0.02, -0.03, 0.01);
  std::vector<ImuSample> all;
  for (int i = 0; i < 1000; ++i) all.push_back(mix.still());
  for (int i = 0; i < 1000; ++i) all.push_back(mix.moving());
  for (int i = 0; i < 1000; ++i) all.push_back(mix.still());
  e = estimate_gyro_bias(all);
  EXPECT_TRUE(e.ready);
  EXPECT_NEAR(e.still_fraction, 2.0 / 3.0, 0.04);  // blocks straddling the edges may go
  const double se = kGyroSigma_radps / std::sqrt(static_cast<double>(e.still_samples));
  EXPECT_LT((e.bias_radps - mix.bias_radps).cwiseAbs().maxCoeff(), 4.5 * se);
  Vec3 plain = Vec3::Zero();
  for (const ImuSample& s : all) plain += s.gyro_radps;
  plain /= static_cast<double>(all.size());
  EXPECT_GT((plain - mix.bias_radps).cwiseAbs().maxCoeff(), 20.0 * se);
}

TEST(GyroBias, SteadyTurnsAndShakingAreNotStill) {
  // A steady 0.5 rad/s turn about gravity: variance-free, but far beyond any zero-rate offset.
  Generator turn(9);
  GyroBiasCalibrator cal;
  for (int i = 0; i < 1000; ++i) cal.add(turn.sample(Vec3(0.0, 0.0, 0.5), Vec3::UnitZ()));
  EXPECT_EQ(cal.estimate().still_samples, 0);

  // A vibrating table: the gyro is quiet, the accelerometer is not.
  Generator shake(10);
  GyroBiasCalibrator cal2;
  std::normal_distribution<double> vib(0.0, 1.0);
  for (int i = 0; i < 1000; ++i) {
    ImuSample s = shake.still();
    s.accel_mps2 += Vec3(vib(shake.rng), vib(shake.rng), vib(shake.rng));
    cal2.add(s);
  }
  EXPECT_EQ(cal2.estimate().still_samples, 0);

  // Samples without gyro or accel never complete a block.
  GyroBiasCalibrator cal3;
  ImuSample empty;
  for (int i = 0; i < 500; ++i) cal3.add(empty);
  EXPECT_EQ(cal3.estimate().total_samples, 0);
}

TEST(GyroBias, ProgressAndSaveRestore) {
  Generator gen(11);
  gen.bias_radps = Vec3(-0.01, 0.004, 0.02);
  GyroBiasParams params;
  params.min_still_samples = 1000;
  GyroBiasCalibrator whole(params);
  GyroBiasCalibrator first(params);
  std::vector<ImuSample> samples;
  for (int i = 0; i < 1500; ++i) samples.push_back(gen.still());
  for (int i = 0; i < 730; ++i) {  // stop mid-block
    whole.add(samples[static_cast<std::size_t>(i)]);
    first.add(samples[static_cast<std::size_t>(i)]);
  }
  EXPECT_NEAR(first.estimate().progress, 700.0 / 1000.0, 1e-12);
  EXPECT_FALSE(first.estimate().ready);
  const GyroBiasCalibrator::State saved = first.state();
  GyroBiasCalibrator second(params);
  second.restore(saved);
  for (std::size_t i = 730; i < samples.size(); ++i) {
    whole.add(samples[i]);
    second.add(samples[i]);
  }
  const GyroBiasEstimate a = whole.estimate();
  const GyroBiasEstimate b = second.estimate();
  EXPECT_EQ(a.still_samples, b.still_samples);
  EXPECT_EQ(a.bias_radps, b.bias_radps);
  EXPECT_TRUE(b.ready);
  EXPECT_DOUBLE_EQ(b.progress, 1.0);
  second.reset();
  EXPECT_EQ(second.estimate().still_samples, 0);
}

TEST(SampleStatistics, MergeEqualsSequentialAdd) {
  Generator gen(12);
  SampleStatistics all, a, b;
  for (int i = 0; i < 300; ++i) {
    const ImuSample s = gen.moving();
    all.add(s);
    (i < 120 ? a : b).add(s);
  }
  a.merge(b);
  EXPECT_EQ(a.gyro_samples, all.gyro_samples);
  EXPECT_LT((a.gyro_mean_radps - all.gyro_mean_radps).norm(), 1e-14);
  EXPECT_LT((a.gyro_m2 - all.gyro_m2).norm(), 1e-10);
  EXPECT_LT((a.accel_std_mps2() - all.accel_std_mps2()).norm(), 1e-12);
}

}  // namespace
}  // namespace imu::fusion
