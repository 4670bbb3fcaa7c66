// Overlapping Allan deviation of a rate signal (gyro [rad/s], accelerometer [m/s^2]) and the
// noise terms read off it, as in IEEE Std 952-1997 annex C:
//
//   theta_k = tau0 * sum_{i<k} y_i                       (angle / velocity, k = 0..N)
//   AVAR(m tau0) = sum_{k=0}^{N-2m} (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2
//                  / (2 (m tau0)^2 (N - 2m + 1))
//
// Terms of the curve sigma(tau):
//   white noise (angle/velocity random walk) N: slope -1/2, sigma(tau) = N / sqrt(tau), read at tau = 1 s;
//     N is the white-noise density of the rate in unit/sqrt(Hz) (= unit/s/sqrt(1/s)).
//   bias instability B: the flat bottom, B = min sigma / sqrt(2 ln 2 / pi) = min sigma / 0.664.
//   rate random walk K: slope +1/2, sigma(tau) = K sqrt(tau / 3), read at tau = 3 s;
//     K is the strength of the bias random walk in unit/sqrt(s) (bias std grows as K sqrt(t)).
// A slope is "seen" where the curve's local log-log slope is within a tolerance of it; the
// line of that slope is fitted through every such point (weighted by how many independent
// clusters each has), which is far steadier than reading a single point. Where both terms
// are seen, each line is fitted to the variance left after removing the other's share
// (sigma^2 - K^2 tau/3 for N, sigma^2 - N^2/tau for K), twice: near the crossing the other
// term would otherwise inflate the reading by several percent.
#pragma once

#include <cmath>
#include <cstddef>
#include <span>
#include <vector>

namespace imu::fusion {

struct AllanPoint {
  double tau_s = 0.0;
  double adev = 0.0;         // Allan deviation, unit of the rate signal
  std::size_t clusters = 0;  // N / m: roughly the number of independent clusters
};

struct AllanCurve {
  double sample_period_s = 0.0;
  std::size_t samples = 0;
  std::vector<AllanPoint> points;  // increasing tau
};

// Cluster sizes m (in samples) spaced evenly on a log scale, `per_decade` of them per decade,
// from 1 up to (samples - 1) / 2 (at least two clusters per point); duplicates removed.
std::vector<std::size_t> log_spaced_cluster_sizes(std::size_t samples, int per_decade = 10);

// The overlapping Allan deviation of `rate` (uniformly sampled every sample_period_s) at
// the given cluster sizes (sizes that do not fit are skipped). Fewer than 3 samples or a
// non-positive period give an empty curve. O(samples) per cluster size, via the running sum.
AllanCurve overlapping_allan_deviation(std::span<const double> rate, double sample_period_s,
                                       std::span<const std::size_t> cluster_sizes);
AllanCurve overlapping_allan_deviation(std::span<const double> rate, double sample_period_s, int per_decade = 10);

struct NoiseTerm {
  bool observed = false;  // the slope was seen on the curve (else value is 0)
  double value = 0.0;
  double tau_from_s = 0.0;  // the tau range the line was fitted over
  double tau_to_s = 0.0;
};

struct NoiseParameters {
  NoiseTerm white_noise_density;  // N: unit/sqrt(Hz); slope -1/2 line at tau = 1 s
  NoiseTerm bias_instability;     // B: unit; min sigma / 0.664
  double bias_instability_tau_s = 0.0;
  bool bias_instability_is_bound = false;  // the curve still falls at its end: B is an upper bound
  NoiseTerm rate_random_walk;              // K: unit/sqrt(s); slope +1/2 line at tau = 3 s
};

struct NoiseReadingOptions {
  double slope_tolerance = 0.15;  // |local slope - target| for a point to belong to the line
};

inline constexpr double kBiasInstabilityFactor = 0.664;  // sqrt(2 ln 2 / pi)

NoiseParameters read_noise_parameters(const AllanCurve& curve, const NoiseReadingOptions& options = {});

// The fitted lines themselves, for plots: N / sqrt(tau) and K sqrt(tau / 3).
inline double white_noise_line(const NoiseParameters& p, double tau_s) {
  return p.white_noise_density.value / std::sqrt(tau_s);
}
inline double rate_random_walk_line(const NoiseParameters& p, double tau_s) {
  return p.rate_random_walk.value * std::sqrt(tau_s / 3.0);
}

}  // namespace imu::fusion
