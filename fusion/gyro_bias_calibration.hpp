// Still-period detection and gyro bias estimation.
//
// Samples are cut into consecutive blocks of a fixed length; a block is "still" when the
// standard deviation of the gyro and of the accelerometer within it (each axis) stays under a
// threshold set a few times above the sensor's white noise. The bias is the mean rate over
// all still blocks, merged exactly (Chan's pairwise update), so the estimate equals the plain
// mean of every still sample. Nothing here allocates; a sample costs a few dozen flops.
//
// Limitation that no variance test can lift: a perfectly steady turn about gravity (a
// turntable) looks like bias. max_abs_bias_radps rejects steady turns faster than any
// plausible MPU-9250 zero-rate offset (datasheet: +-5 deg/s).
#pragma once

#include <cstdint>
#include <span>

#include "fusion/types.hpp"

namespace imu::fusion {

struct StillnessParams {
  // 0.5 s at 100 Hz: enough samples for a variance (its relative error ~ 1/sqrt(2(n-1)) = 10 %),
  // short enough that a board put down is recognised quickly.
  int block_samples = 50;
  // ~8x the MPU-9250 gyro noise at 100 Hz (sqrt(3.046e-6) = 1.75e-3 rad/s); a hand holding the
  // board still trembles at ~0.02-0.05 rad/s.
  double gyro_std_max_radps = 0.015;
  // ~3x the MPU-9250 accelerometer noise at 100 Hz (sqrt(0.006) = 0.077 m/s^2).
  double accel_std_max_mps2 = 0.25;
};

// Mean and spread of one block (or of many merged blocks) of samples.
struct SampleStatistics {
  std::int64_t gyro_samples = 0;
  Vec3 gyro_mean_radps = Vec3::Zero();
  Vec3 gyro_m2 = Vec3::Zero();  // sum of squared deviations from the mean, per axis
  std::int64_t accel_samples = 0;
  Vec3 accel_mean_mps2 = Vec3::Zero();
  Vec3 accel_m2 = Vec3::Zero();

  void add(const ImuSample& sample);
  void merge(const SampleStatistics& other);  // exact: as if every sample had been add()ed
  Vec3 gyro_std_radps() const;                // sample standard deviation (n - 1), per axis
  Vec3 accel_std_mps2() const;
};

// Decides, block by block, whether the sensor was still.
class StillnessDetector {
 public:
  struct State {
    SampleStatistics current;  // the block being filled
    SampleStatistics last;     // the last completed block
    bool last_still = false;
    int current_samples = 0;
  };

  explicit StillnessDetector(const StillnessParams& params = {});

  // Adds one sample (one that carries neither gyro nor accel is ignored). Returns true when
  // this sample completed a block; last_block() and last_block_still() then describe it.
  bool add(const ImuSample& sample);
  const SampleStatistics& last_block() const { return state_.last; }
  bool last_block_still() const { return state_.last_still; }

  // The still test on its own, for blocks gathered elsewhere.
  bool is_still(const SampleStatistics& block) const;

  const StillnessParams& params() const { return params_; }
  const State& state() const { return state_; }
  void restore(const State& state) { state_ = state; }
  void reset() { state_ = State{}; }

 private:
  StillnessParams params_;
  State state_;
};

struct GyroBiasParams {
  StillnessParams still;
  // A still block whose mean rate exceeds this is a steady turn, not an offset: 0.2 rad/s is
  // 11 deg/s, twice the MPU-9250's worst-case zero-rate offset.
  double max_abs_bias_radps = 0.2;
  // Still samples needed before the estimate counts as ready: 5 s at 100 Hz puts the
  // standard error at 1.75e-3 / sqrt(500) = 8e-5 rad/s (0.004 deg/s) per axis.
  std::int64_t min_still_samples = 500;
};

struct GyroBiasEstimate {
  Vec3 bias_radps = Vec3::Zero();            // mean rate over the still samples
  Vec3 std_radps = Vec3::Zero();             // spread of those samples, per axis
  Vec3 standard_error_radps = Vec3::Zero();  // std / sqrt(still_samples)
  std::int64_t still_samples = 0;
  std::int64_t total_samples = 0;  // gyro samples in completed blocks
  std::int64_t still_blocks = 0;
  std::int64_t total_blocks = 0;
  double still_fraction = 0.0;  // still_samples / total_samples
  double progress = 0.0;        // 0..1: still_samples / min_still_samples
  bool ready = false;           // enough still samples for a trustworthy bias
};

class GyroBiasCalibrator {
 public:
  struct State {
    StillnessDetector::State detector;
    SampleStatistics still;  // every still block merged
    std::int64_t total_samples = 0;
    std::int64_t still_blocks = 0;
    std::int64_t total_blocks = 0;
  };

  explicit GyroBiasCalibrator(const GyroBiasParams& params = {});

  void add(const ImuSample& sample);  // allocation-free
  GyroBiasEstimate estimate() const;

  const GyroBiasParams& params() const { return params_; }
  State state() const;
  void restore(const State& state);
  void reset();

 private:
  GyroBiasParams params_;
  StillnessDetector detector_;
  SampleStatistics still_;
  std::int64_t total_samples_ = 0;
  std::int64_t still_blocks_ = 0;
  std::int64_t total_blocks_ = 0;
};

// Batch form over a recording.
GyroBiasEstimate estimate_gyro_bias(std::span<const ImuSample> samples, const GyroBiasParams& params = {});

}  // namespace imu::fusion
