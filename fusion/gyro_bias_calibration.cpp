#include "fusion/gyro_bias_calibration.hpp"

#include <algorithm>
#include <cmath>

namespace imu::fusion {

namespace {

// Welford's running update of one vector quantity.
void welford_add(std::int64_t& n, Vec3& mean, Vec3& m2, const Vec3& x) {
  ++n;
  const Vec3 delta = x - mean;
  mean += delta / static_cast<double>(n);
  m2 += delta.cwiseProduct(x - mean);
}

// Chan et al.'s exact merge of two partial means and squared-deviation sums.
void chan_merge(std::int64_t& n, Vec3& mean, Vec3& m2, std::int64_t n_b, const Vec3& mean_b, const Vec3& m2_b) {
  if (n_b == 0) return;
  if (n == 0) {
    n = n_b;
    mean = mean_b;
    m2 = m2_b;
    return;
  }
  const double na = static_cast<double>(n);
  const double nb = static_cast<double>(n_b);
  const double total = na + nb;
  const Vec3 delta = mean_b - mean;
  mean += delta * (nb / total);
  m2 += m2_b + delta.cwiseProduct(delta) * (na * nb / total);
  n += n_b;
}

Vec3 sample_std(std::int64_t n, const Vec3& m2) {
  if (n < 2) return Vec3::Zero();
  return (m2 / static_cast<double>(n - 1)).cwiseMax(0.0).cwiseSqrt();
}

}  // namespace

void SampleStatistics::add(const ImuSample& sample) {
  if (sample.has_gyro) welford_add(gyro_samples, gyro_mean_radps, gyro_m2, sample.gyro_radps);
  if (sample.has_accel) welford_add(accel_samples, accel_mean_mps2, accel_m2, sample.accel_mps2);
}

void SampleStatistics::merge(const SampleStatistics& other) {
  chan_merge(gyro_samples, gyro_mean_radps, gyro_m2, other.gyro_samples, other.gyro_mean_radps, other.gyro_m2);
  chan_merge(accel_samples, accel_mean_mps2, accel_m2, other.accel_samples, other.accel_mean_mps2, other.accel_m2);
}

Vec3 SampleStatistics::gyro_std_radps() const { return sample_std(gyro_samples, gyro_m2); }
Vec3 SampleStatistics::accel_std_mps2() const { return sample_std(accel_samples, accel_m2); }

StillnessDetector::StillnessDetector(const StillnessParams& params) : params_(params) {
  params_.block_samples = std::max(params_.block_samples, 4);
}

bool StillnessDetector::is_still(const SampleStatistics& block) const {
  // A quantity judges only with enough samples for a variance; the block needs at least
  // one quantity that judged, and every quantity that judged must be quiet.
  const std::int64_t min_n = std::max<std::int64_t>(3, params_.block_samples / 2);
  const bool gyro_judges = block.gyro_samples >= min_n;
  const bool accel_judges = block.accel_samples >= min_n;
  if (!gyro_judges && !accel_judges) return false;
  if (gyro_judges && block.gyro_std_radps().maxCoeff() > params_.gyro_std_max_radps) return false;
  if (accel_judges && block.accel_std_mps2().maxCoeff() > params_.accel_std_max_mps2) return false;
  // NaN statistics (a corrupt sample) fail the tests above only by accident: reject explicitly.
  if (gyro_judges && !block.gyro_m2.allFinite()) return false;
  if (accel_judges && !block.accel_m2.allFinite()) return false;
  return true;
}

bool StillnessDetector::add(const ImuSample& sample) {
  if (!sample.has_gyro && !sample.has_accel) return false;
  state_.current.add(sample);
  if (++state_.current_samples < params_.block_samples) return false;
  state_.last = state_.current;
  state_.last_still = is_still(state_.last);
  state_.current = SampleStatistics{};
  state_.current_samples = 0;
  return true;
}

GyroBiasCalibrator::GyroBiasCalibrator(const GyroBiasParams& params) : params_(params), detector_(params.still) {}

void GyroBiasCalibrator::add(const ImuSample& sample) {
  if (!detector_.add(sample)) return;
  const SampleStatistics& block = detector_.last_block();
  if (block.gyro_samples == 0) return;  // an accel-only block says nothing about the gyro
  ++total_blocks_;
  total_samples_ += block.gyro_samples;
  if (!detector_.last_block_still()) return;
  if (block.gyro_mean_radps.cwiseAbs().maxCoeff() > params_.max_abs_bias_radps) return;
  if (block.gyro_samples < 2) return;
  ++still_blocks_;
  still_.merge(block);
}

GyroBiasEstimate GyroBiasCalibrator::estimate() const {
  GyroBiasEstimate e;
  e.still_samples = still_.gyro_samples;
  e.total_samples = total_samples_;
  e.still_blocks = still_blocks_;
  e.total_blocks = total_blocks_;
  e.still_fraction =
      total_samples_ > 0 ? static_cast<double>(e.still_samples) / static_cast<double>(total_samples_) : 0.0;
  const double need = static_cast<double>(std::max<std::int64_t>(params_.min_still_samples, 1));
  e.progress = std::min(1.0, static_cast<double>(e.still_samples) / need);
  e.ready = e.still_samples >= std::max<std::int64_t>(params_.min_still_samples, 2);
  if (e.still_samples > 0) {
    e.bias_radps = still_.gyro_mean_radps;
    e.std_radps = still_.gyro_std_radps();
    e.standard_error_radps = e.std_radps / std::sqrt(static_cast<double>(e.still_samples));
  }
  return e;
}

GyroBiasCalibrator::State GyroBiasCalibrator::state() const {
  return State{detector_.state(), still_, total_samples_, still_blocks_, total_blocks_};
}

void GyroBiasCalibrator::restore(const State& state) {
  detector_.restore(state.detector);
  still_ = state.still;
  total_samples_ = state.total_samples;
  still_blocks_ = state.still_blocks;
  total_blocks_ = state.total_blocks;
}

void GyroBiasCalibrator::reset() { restore(State{}); }

GyroBiasEstimate estimate_gyro_bias(std::span<const ImuSample> samples, const GyroBiasParams& params) {
  GyroBiasCalibrator calibrator(params);
  for (const ImuSample& s : samples) calibrator.add(s);
  return calibrator.estimate();
}

}  // namespace imu::fusion
