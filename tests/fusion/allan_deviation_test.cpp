// Known answers for the overlapping Allan deviation and the noise terms read off it:
// synthetic white noise of a known density plus a bias random walk of a known strength.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "fusion/allan_deviation.hpp"

namespace imu::fusion {
namespace {

// y_i = N * sqrt(fs) * w_i + b_i,  b_{i+1} = b_i + K * sqrt(dt) * v_i  (w, v standard normal)
std::vector<double> synthesize(double density, double walk, double rate_hz, double duration_s, unsigned seed,
                               double offset = 0.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const auto n = static_cast<std::size_t>(duration_s * rate_hz);
  const double dt = 1.0 / rate_hz;
  std::vector<double> y(n);
  double bias = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    y[i] = offset + bias + density * std::sqrt(rate_hz) * normal(rng);
    bias += walk * std::sqrt(dt) * normal(rng);
  }
  return y;
}

TEST(AllanDeviation, ClusterSizesAreLogSpacedAndFit) {
  const auto sizes = log_spaced_cluster_sizes(10001, 10);
  ASSERT_FALSE(sizes.empty());
  EXPECT_EQ(sizes.front(), 1u);
  EXPECT_LE(sizes.back(), 5000u);
  EXPECT_GE(sizes.back(), 4000u);  // reaches up to (N-1)/2
  for (std::size_t i = 1; i < sizes.size(); ++i) EXPECT_GT(sizes[i], sizes[i - 1]);
  // about 10 per decade: 1..5000 spans 3.7 decades
  EXPECT_GE(sizes.size(), 30u);
  EXPECT_LE(sizes.size(), 40u);
  EXPECT_TRUE(log_spaced_cluster_sizes(2, 10).empty());
}

TEST(AllanDeviation, HandComputedValue) {
  // y = [1, -1, 1, -1, 3], tau0 = 1, m = 1: theta (mean 0.6 removed) and
  // AVAR = sum (y_{k+1} - y_k)^2 / (2 * 4) over k = 0..3 = (4 + 4 + 4 + 16) / 8 = 3.5.
  const std::vector<double> y{1, -1, 1, -1, 3};
  const std::vector<std::size_t> m{1, 2};
  const AllanCurve c = overlapping_allan_deviation(y, 1.0, m);
  ASSERT_EQ(c.points.size(), 2u);
  EXPECT_NEAR(c.points[0].adev, std::sqrt(3.5), 1e-12);
  // m = 2: cluster means [0, 0, 1, 1] -> differences over k = 0,1: (mean(y2,y3) - mean(y0,y1))
  // = 0 and (mean(y3,y4) - mean(y1,y2)) = 1; AVAR = (0 + 1) / (2 * 2) = 0.25.
  EXPECT_NEAR(c.points[1].adev, 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(c.points[1].tau_s, 2.0);
}

TEST(AllanDeviation, PureWhiteNoiseFollowsMinusHalfSlopeAndGivesItsDensity) {
  const double density = 1.745e-4;  // 0.01 deg/s/sqrt(Hz) in rad/s/sqrt(Hz)
  const auto y = synthesize(density, 0.0, 100.0, 600.0, 1);
  const AllanCurve c = overlapping_allan_deviation(y, 0.01);
  for (const AllanPoint& p : c.points) {
    if (p.clusters < 100) continue;  // the estimate's own scatter grows as 1/sqrt(clusters)
    EXPECT_NEAR(p.adev, density / std::sqrt(p.tau_s), 0.12 * density / std::sqrt(p.tau_s)) << "tau " << p.tau_s;
  }
  const NoiseParameters n = read_noise_parameters(c);
  ASSERT_TRUE(n.white_noise_density.observed);
  EXPECT_NEAR(n.white_noise_density.value, density, 0.03 * density);
  EXPECT_FALSE(n.rate_random_walk.observed) << "no random walk in the signal, K = " << n.rate_random_walk.value;
}

TEST(AllanDeviation, WhiteNoisePlusRandomWalkRecoveredWithinTenPercent) {
  // Gyro-like: N = 0.01 deg/s/sqrt(Hz), K chosen so the crossing (tau = sqrt(3) N / K) is at
  // about 2 s and an hour of data shows a long +1/2 stretch.
  const double density = 1.745e-4;
  const double walk = 1.5e-4;
  const auto y = synthesize(density, walk, 100.0, 3600.0, 7, 0.05);  // with a constant bias
  const AllanCurve c = overlapping_allan_deviation(y, 0.01);
  const NoiseParameters n = read_noise_parameters(c);
  ASSERT_TRUE(n.white_noise_density.observed);
  ASSERT_TRUE(n.rate_random_walk.observed);
  EXPECT_NEAR(n.white_noise_density.value, density, 0.10 * density);
  EXPECT_NEAR(n.rate_random_walk.value, walk, 0.10 * walk);
  // The bottom lies near the crossing and is not at the end of the curve.
  EXPECT_FALSE(n.bias_instability_is_bound);
  EXPECT_GT(n.bias_instability_tau_s, 0.5);
  EXPECT_LT(n.bias_instability_tau_s, 10.0);
  // At the minimum sigma^2 = N^2/tau + K^2 tau/3 is smallest: 2 N K / sqrt(3).
  const double min_adev = std::sqrt(2.0 * density * walk / std::sqrt(3.0));
  EXPECT_NEAR(n.bias_instability.value * kBiasInstabilityFactor, min_adev, 0.15 * min_adev);
}

TEST(AllanDeviation, AccelerometerLikeSignalWithGravityOffset) {
  // 300 ug/sqrt(Hz) on an axis that reads 9.81 m/s^2: the offset must not cost precision.
  const double density = 300e-6 * 9.80665;
  const auto y = synthesize(density, 0.0, 100.0, 300.0, 11, 9.80665);
  const NoiseParameters n = read_noise_parameters(overlapping_allan_deviation(y, 0.01));
  ASSERT_TRUE(n.white_noise_density.observed);
  EXPECT_NEAR(n.white_noise_density.value, density, 0.05 * density);
}

TEST(AllanDeviation, DegenerateInputs) {
  EXPECT_TRUE(overlapping_allan_deviation(std::vector<double>{1.0, 2.0}, 0.01).points.empty());
  EXPECT_TRUE(overlapping_allan_deviation(std::vector<double>(100, 1.0), 0.0).points.empty());
  // A constant signal has zero deviation: nothing is "observed", nothing divides by zero.
  const NoiseParameters n = read_noise_parameters(overlapping_allan_deviation(std::vector<double>(1000, 1.0), 0.01));
  EXPECT_FALSE(n.white_noise_density.observed);
  EXPECT_FALSE(n.rate_random_walk.observed);
  EXPECT_FALSE(n.bias_instability.observed);
}

}  // namespace
}  // namespace imu::fusion
