#include "fusion/allan_deviation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace imu::fusion {

std::vector<std::size_t> log_spaced_cluster_sizes(std::size_t samples, int per_decade) {
  std::vector<std::size_t> sizes;
  if (samples < 3 || per_decade <= 0) return sizes;
  const std::size_t largest = (samples - 1) / 2;
  const double step = std::pow(10.0, 1.0 / per_decade);
  for (double m = 1.0; m <= static_cast<double>(largest) + 0.5; m *= step) {
    const auto size = static_cast<std::size_t>(std::llround(m));
    if (size >= 1 && size <= largest && (sizes.empty() || sizes.back() != size)) sizes.push_back(size);
  }
  // The longest cluster time is where rate random walk shows most: always include it.
  if (sizes.back() != largest) sizes.push_back(largest);
  return sizes;
}

AllanCurve overlapping_allan_deviation(std::span<const double> rate, double sample_period_s,
                                       std::span<const std::size_t> cluster_sizes) {
  AllanCurve curve;
  curve.sample_period_s = sample_period_s;
  curve.samples = rate.size();
  if (rate.size() < 3 || !(sample_period_s > 0.0)) return curve;
  // The running integral theta; the mean is removed first so that theta stays small and the
  // second differences do not lose digits to a large constant offset (a gravity axis).
  double mean = 0.0;
  for (double y : rate) mean += y;
  mean /= static_cast<double>(rate.size());
  std::vector<double> theta(rate.size() + 1, 0.0);
  for (std::size_t i = 0; i < rate.size(); ++i) theta[i + 1] = theta[i] + (rate[i] - mean) * sample_period_s;
  const std::size_t n = rate.size();
  for (std::size_t m : cluster_sizes) {
    if (m == 0 || 2 * m > n) continue;
    const std::size_t terms = n - 2 * m + 1;
    double sum = 0.0;
    for (std::size_t k = 0; k < terms; ++k) {
      const double d = theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k];
      sum += d * d;
    }
    const double tau = static_cast<double>(m) * sample_period_s;
    const double avar = sum / (2.0 * tau * tau * static_cast<double>(terms));
    curve.points.push_back({tau, std::sqrt(avar), n / m});
  }
  return curve;
}

AllanCurve overlapping_allan_deviation(std::span<const double> rate, double sample_period_s, int per_decade) {
  const std::vector<std::size_t> sizes = log_spaced_cluster_sizes(rate.size(), per_decade);
  return overlapping_allan_deviation(rate, sample_period_s, sizes);
}

namespace {

// d log(sigma) / d log(tau) at point i, from its neighbours (one-sided at the ends).
double local_slope(const std::vector<AllanPoint>& p, std::size_t i) {
  const std::size_t lo = i == 0 ? 0 : i - 1;
  const std::size_t hi = i + 1 < p.size() ? i + 1 : i;
  if (lo == hi || p[lo].adev <= 0.0 || p[hi].adev <= 0.0) return std::numeric_limits<double>::quiet_NaN();
  return (std::log(p[hi].adev) - std::log(p[lo].adev)) / (std::log(p[hi].tau_s) - std::log(p[lo].tau_s));
}

// Fits sigma^2 - other(tau) = c * tau^exponent through the selected points in log space with
// the slope fixed (weights = clusters); returns sqrt(c), or NaN when nothing is left.
template <class Other>
double fit_fixed_slope(const std::vector<AllanPoint>& p, const std::vector<std::size_t>& selected, double exponent,
                       const Other& other) {
  double weighted = 0.0;
  double weights = 0.0;
  for (std::size_t i : selected) {
    const double variance = p[i].adev * p[i].adev - other(p[i].tau_s);
    if (!(variance > 0.0)) continue;  // the other term explains all of it: no information here
    const double w = static_cast<double>(p[i].clusters);
    weighted += w * (std::log(variance) - exponent * std::log(p[i].tau_s));
    weights += w;
  }
  return weights > 0.0 ? std::sqrt(std::exp(weighted / weights)) : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace

NoiseParameters read_noise_parameters(const AllanCurve& curve, const NoiseReadingOptions& options) {
  NoiseParameters out;
  const std::vector<AllanPoint>& p = curve.points;
  if (p.size() < 2) return out;

  std::size_t lowest = 0;
  for (std::size_t i = 1; i < p.size(); ++i)
    if (p[i].adev < p[lowest].adev) lowest = i;
  out.bias_instability.observed = p[lowest].adev > 0.0;
  out.bias_instability.value = p[lowest].adev / kBiasInstabilityFactor;
  out.bias_instability.tau_from_s = out.bias_instability.tau_to_s = p[lowest].tau_s;
  out.bias_instability_tau_s = p[lowest].tau_s;
  out.bias_instability_is_bound = lowest + 1 == p.size();

  // White noise left of the minimum, rate random walk right of it.
  std::vector<std::size_t> white;
  std::vector<std::size_t> walk;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double slope = local_slope(p, i);
    if (!std::isfinite(slope)) continue;
    if (i <= lowest && std::abs(slope + 0.5) <= options.slope_tolerance) white.push_back(i);
    if (i >= lowest && std::abs(slope - 0.5) <= options.slope_tolerance) walk.push_back(i);
  }
  double n_density = 0.0;  // N
  double k_walk = 0.0;     // K
  const auto white_share = [&](double tau) { return n_density * n_density / tau; };
  const auto walk_share = [&](double tau) { return k_walk * k_walk * tau / 3.0; };
  for (int pass = 0; pass < 3; ++pass) {
    if (!white.empty()) {
      const double n = fit_fixed_slope(p, white, -1.0, walk_share);
      if (std::isfinite(n)) n_density = n;
    }
    if (!walk.empty()) {
      // sigma^2 = K^2 tau / 3  ->  fit c tau with c = K^2 / 3
      const double c_sqrt = fit_fixed_slope(p, walk, 1.0, white_share);
      if (std::isfinite(c_sqrt)) k_walk = c_sqrt * std::sqrt(3.0);
    }
  }
  if (n_density > 0.0) {
    out.white_noise_density = {true, n_density, p[white.front()].tau_s, p[white.back()].tau_s};
  }
  if (k_walk > 0.0) {
    out.rate_random_walk = {true, k_walk, p[walk.front()].tau_s, p[walk.back()].tau_s};
  }
  return out;
}

}  // namespace imu::fusion
