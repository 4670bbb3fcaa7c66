// Cost of the estimator (Google Benchmark): the whole per-cycle update of BoardEstimator
// (calibration -> array combination -> EKF) for 1, 2, 4 and 8 sensors, the same with every
// cache cold (BM_BoardEstimatorUpdateCold: what a 100 Hz service pays), the array combination
// alone (BM_SensorArrayCombine) and the EKF alone (BM_AttitudeEkfUpdate), the calibration fits,
// and offline replay throughput on a BROAD trial.
//
//   estimator_benchmark [--benchmark_filter=REGEX] [--benchmark_min_time=0.5]
//
// The per-sensor-sample figure (counter "ns_per_sensor_sample") is what the product's
// cost target is stated in (docs/results.md). Inputs are generated before the timed loop, so only the estimator is
// measured.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "fusion/accel_calibration.hpp"
#include "fusion/board_estimator.hpp"
#include "fusion/mag_calibration.hpp"
#include "fusion/rotation.hpp"
#include "hal/recording/replay_csv.hpp"

namespace {

using imu::fusion::BoardEstimator;
using imu::fusion::BoardEstimatorParams;
using imu::fusion::ImuSample;
using imu::fusion::Mat3;
using imu::fusion::Quat;
using imu::fusion::Vec3;

constexpr double kRateHz = 100.0;
constexpr int kCycles = 4096;  // one pre-generated input loop, replayed with advancing time

// The thesis grid, repeated at a second height for more than four sensors.
Vec3 grid_position_m(int k) { return Vec3(0.0254 * (k % 2), 0.03556 * ((k / 2) % 2), 0.01 * (k / 4)); }

BoardEstimatorParams params_for(int sensors) {
  BoardEstimatorParams p;
  p.array.sensor_count = sensors;
  for (int k = 0; k < sensors; ++k) {
    p.array.geometry[static_cast<std::size_t>(k)].position_m = grid_position_m(k);
  }
  return p;
}

// A board turning about all axes with MPU-9250-like noise; every sensor gets its own noise.
// Yaw, pitch and roll are sines whose periods divide the input loop (3, 5 and 7 per loop), so
// the attitude at the loop's end is the one at its start and the replayed input never jumps
// (a jump at each restart would be taken for travel by motion model auto's bounded twin, and
// the pair would follow its free filter instead of the default's bounded one). Peak rates
// about 0.55, 0.38 and 0.64 rad/s; the gyro reads the rotation of each interval.
std::vector<ImuSample> moving_board_samples(int sensors, int cycles) {
  std::mt19937 rng(7);
  std::normal_distribution<double> gyro_noise(0.0, 0.0017);
  std::normal_distribution<double> accel_noise(0.0, 0.03);
  std::normal_distribution<double> mag_noise(0.0, 0.6);
  const Vec3 gravity_world(0.0, 0.0, 9.80665);
  const Vec3 field_world_uT(0.0, 21.5, -44.0);
  std::vector<ImuSample> out(static_cast<std::size_t>(sensors * cycles));
  const double dt = 1.0 / kRateHz;
  const double loop_rad_per_s = 2.0 * imu::fusion::kPi / (cycles * dt);
  auto attitude = [&](double t) {
    const double yaw = 1.2 * std::sin(3.0 * loop_rad_per_s * t);
    const double pitch = 0.5 * std::sin(5.0 * loop_rad_per_s * t + 1.0);
    const double roll = 0.6 * std::sin(7.0 * loop_rad_per_s * t + 2.0);
    return Quat(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
                Eigen::AngleAxisd(roll, Vec3::UnitX()));
  };
  for (int c = 0; c < cycles; ++c) {
    const double t = c * dt;
    const Quat q = attitude(t);
    const Eigen::AngleAxisd step(attitude(t - dt).conjugate() * q);  // the interval's rotation
    const Vec3 omega = step.axis() * (step.angle() / dt);
    const Mat3 R_board_from_world = q.toRotationMatrix().transpose();
    for (int k = 0; k < sensors; ++k) {
      ImuSample& s = out[static_cast<std::size_t>(c * sensors + k)];
      s.t_s = t;
      s.gyro_radps = omega + Vec3(gyro_noise(rng), gyro_noise(rng), gyro_noise(rng));
      s.accel_mps2 = R_board_from_world * gravity_world + Vec3(accel_noise(rng), accel_noise(rng), accel_noise(rng));
      s.field_uT = R_board_from_world * field_world_uT + Vec3(mag_noise(rng), mag_noise(rng), mag_noise(rng));
      s.has_gyro = s.has_accel = s.has_mag = true;
    }
  }
  return out;
}

// Feeds the moving board, one cycle per iteration, to `cycle_fn(span of the cycle's samples)`
// and reports the cost per sensor sample.
template <typename CycleFn>
void run_moving_board(benchmark::State& state, int sensors, CycleFn&& cycle_fn) {
  std::vector<ImuSample> samples = moving_board_samples(sensors, kCycles);
  std::size_t cycle = 0;
  double t_offset_s = 0.0;
  for (auto _ : state) {
    // Time keeps increasing when the input loop restarts (the filter sees one long run).
    ImuSample* row = &samples[cycle * static_cast<std::size_t>(sensors)];
    for (int k = 0; k < sensors; ++k) row[k].t_s += t_offset_s;
    cycle_fn(std::span<const ImuSample>(row, static_cast<std::size_t>(sensors)));
    for (int k = 0; k < sensors; ++k) row[k].t_s -= t_offset_s;
    if (++cycle == kCycles) {
      cycle = 0;
      t_offset_s += kCycles / kRateHz;
    }
  }
  state.SetItemsProcessed(state.iterations() * sensors);
  state.counters["ns_per_sensor_sample"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * sensors,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert, benchmark::Counter::OneK::kIs1000);
}

void BM_BoardEstimatorUpdate(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  BoardEstimator estimator(params_for(sensors));
  run_moving_board(state, sensors,
                   [&](std::span<const ImuSample> cycle) { benchmark::DoNotOptimize(estimator.update(cycle)); });
}
BENCHMARK(BM_BoardEstimatorUpdate)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

// The moving board through a motion_model auto estimator; counters: the share of updates that
// followed the free filter, and the refusals of the run.
void run_switching_estimator(benchmark::State& state, int sensors, BoardEstimator& estimator) {
  std::int64_t following_free = 0;
  run_moving_board(state, sensors, [&](std::span<const ImuSample> cycle) {
    benchmark::DoNotOptimize(estimator.update(cycle));
    following_free += estimator.estimate().motion_bounded ? 0 : 1;
  });
  state.counters["following_free"] =
      static_cast<double>(following_free) / static_cast<double>(std::max<std::int64_t>(state.iterations(), 1));
  state.counters["motion_resets"] = estimator.estimate().motion_resets;
}

// BM_BoardEstimatorUpdate under the daemon's default fusion.motion_model, auto, on this board
// that does not travel: the bounded filter is followed and the free one waits
// (fusion/motion_switching_ekf.hpp).
void BM_BoardEstimatorUpdateAutoMotion(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  BoardEstimatorParams params = params_for(sensors);
  params.switch_motion_model = true;
  BoardEstimator estimator(params);
  run_switching_estimator(state, sensors, estimator);
}
BENCHMARK(BM_BoardEstimatorUpdateAutoMotion)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

// auto after travel: the output follows the free filter and both filters run, the dearer case
// (until travel_hold_s without another refusal). Before the timed loop the input's loop runs
// once, ending where the timed one starts, with 3 m/s² of horizontal push for its first 5 s:
// the bounded twin takes it for travel, and a hold without end keeps the free filter followed.
void BM_BoardEstimatorUpdateAutoMotionTravelling(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  BoardEstimatorParams params = params_for(sensors);
  params.switch_motion_model = true;
  params.motion_switching.travel_hold_s = 1e9;
  BoardEstimator estimator(params);
  std::vector<ImuSample> lead_in = moving_board_samples(sensors, kCycles);
  for (int c = 0; c < kCycles; ++c) {
    ImuSample* row = &lead_in[static_cast<std::size_t>(c * sensors)];
    for (int k = 0; k < sensors; ++k) {
      row[k].t_s -= kCycles / kRateHz;
      if (c < 500) row[k].accel_mps2 += Vec3(3.0, 0.0, 0.0);  // board axes: enough for the twin
    }
    estimator.update(std::span<const ImuSample>(row, static_cast<std::size_t>(sensors)));
  }
  if (estimator.estimate().motion_bounded) state.SkipWithError("the lead-in was not taken for travel");
  run_switching_estimator(state, sensors, estimator);
}
BENCHMARK(BM_BoardEstimatorUpdateAutoMotionTravelling)->Arg(1)->Arg(4);

// fusion.motion_model bounded: the bounded-motion filter alone (its velocity and position
// states make it the dearer of the two that auto runs).
void BM_BoardEstimatorUpdateBoundedMotion(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  BoardEstimatorParams params = params_for(sensors);
  params.ekf = imu::fusion::bounded_motion_params(params.ekf);
  BoardEstimator estimator(params);
  run_moving_board(state, sensors,
                   [&](std::span<const ImuSample> cycle) { benchmark::DoNotOptimize(estimator.update(cycle)); });
}
BENCHMARK(BM_BoardEstimatorUpdateBoundedMotion)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

// One update after everything it uses has left the caches. The loops above run it back to
// back, so its code and data stay in L1 and L2; a 100 Hz service runs it once every 10 ms,
// after other threads and processes have had the CPU. Before each timed update 64 MiB
// (twice this machine's L3) are written; only the update is timed (by hand, steady clock),
// so the eviction and the timer's own cost are not counted. Worst case: a quiet machine keeps
// some of it in L3. Args: sensors, motion model (0 free, 1 auto, the daemon's default).
void BM_BoardEstimatorUpdateCold(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  BoardEstimatorParams params = params_for(sensors);
  params.switch_motion_model = state.range(1) != 0;
  BoardEstimator estimator(params);
  static std::vector<unsigned char> other_work(64u << 20);
  unsigned char stamp = 0;
  run_moving_board(state, sensors, [&](std::span<const ImuSample> cycle) {
    ++stamp;
    for (std::size_t i = 0; i < other_work.size(); i += 64) other_work[i] = stamp;
    benchmark::ClobberMemory();
    const auto t0 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(estimator.update(cycle));
    benchmark::ClobberMemory();
    const auto t1 = std::chrono::steady_clock::now();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
  });
}
BENCHMARK(BM_BoardEstimatorUpdateCold)
    ->Args({1, 0})
    ->Args({1, 1})
    ->Args({4, 0})
    ->Args({4, 1})
    ->UseManualTime()
    ->Iterations(500);

// The array's share alone (geometry, lever arms, weights, voting, relative biases), on the same
// input, so that its cost can be told from the EKF's.
void BM_SensorArrayCombine(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  imu::fusion::SensorArray array(params_for(sensors).array);
  run_moving_board(state, sensors,
                   [&](std::span<const ImuSample> cycle) { benchmark::DoNotOptimize(array.combine(cycle)); });
}
BENCHMARK(BM_SensorArrayCombine)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

// The EKF's share alone: the array's outputs for the moving board are made first, then only
// AttitudeEkf::update is timed (per board sample, whatever the sensor count behind it).
void BM_AttitudeEkfUpdate(benchmark::State& state) {
  const int sensors = static_cast<int>(state.range(0));
  const BoardEstimatorParams params = params_for(sensors);
  const std::vector<ImuSample> samples = moving_board_samples(sensors, kCycles);
  imu::fusion::SensorArray array(params.array);
  std::vector<imu::fusion::BoardSample> boards;
  boards.reserve(kCycles);
  for (std::size_t c = 0; c < static_cast<std::size_t>(kCycles); ++c)
    boards.push_back(array.combine(std::span<const ImuSample>(&samples[c * static_cast<std::size_t>(sensors)],
                                                              static_cast<std::size_t>(sensors))));
  imu::fusion::AttitudeEkf ekf(params.ekf);
  std::size_t cycle = 0;
  double t_offset_s = 0.0;
  for (auto _ : state) {
    imu::fusion::BoardSample b = boards[cycle];
    b.t_s += t_offset_s;
    ekf.update(b);
    benchmark::DoNotOptimize(ekf.state());
    if (++cycle == boards.size()) {
      cycle = 0;
      t_offset_s += kCycles / kRateHz;
    }
  }
}
BENCHMARK(BM_AttitudeEkfUpdate)->Arg(1)->Arg(4);

// Magnetometer ellipsoid fit + Levenberg-Marquardt refinement on a 2000-sample tumble.
void BM_MagCalibrationFit(benchmark::State& state) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.6);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Mat3 soft;
  soft << 1.08, 0.04, -0.02, 0.04, 0.93, 0.05, -0.02, 0.05, 1.02;
  const Vec3 hard(25.0, -12.0, 40.0);
  std::vector<Vec3> field_uT;
  for (int i = 0; i < 2000; ++i) {
    Vec3 d(u(rng), u(rng), u(rng));
    if (d.norm() < 1e-3) continue;
    d.normalize();
    field_uT.push_back(soft.inverse() * (49.0 * d) + hard + Vec3(noise(rng), noise(rng), noise(rng)));
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(imu::fusion::fit_mag_calibration(field_uT));
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(field_uT.size()));
}
BENCHMARK(BM_MagCalibrationFit)->Unit(benchmark::kMicrosecond);

// Accelerometer bias/scale/misalignment from six faces plus six tilted poses.
void BM_AccelCalibrationFit(benchmark::State& state) {
  std::vector<imu::fusion::StaticPose> poses;
  const Vec3 bias(0.1, -0.05, 0.2);
  Mat3 scale = Mat3::Identity();
  scale(0, 0) = 1.01;
  scale(1, 1) = 0.99;
  scale(0, 1) = 0.003;
  for (int i = 0; i < 12; ++i) {
    Vec3 up = i < 6 ? imu::fusion::face_up_axis(i)
                    : Vec3(std::cos(i * 1.1), std::sin(i * 0.7), std::cos(i * 0.3)).normalized();
    imu::fusion::StaticPose pose;
    pose.accel_mean_mps2 = scale * (9.80665 * up) + bias;
    pose.accel_std_mps2 = Vec3::Constant(0.03);
    pose.samples = 200;
    pose.face = i < 6 ? i : -1;
    poses.push_back(pose);
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(imu::fusion::fit_accel_calibration(poses));
  }
}
BENCHMARK(BM_AccelCalibrationFit)->Unit(benchmark::kMicrosecond);

// Offline replay: CSV parsing and the estimator on a BROAD trial, in sensor samples per second.
void BM_ReplayThroughput(benchmark::State& state) {
  const std::filesystem::path trial =
      std::filesystem::path(IMU_SHARED_DIR) / "data/broad/07_undisturbed_fast_rotation_B/input.csv.gz";
  if (!std::filesystem::exists(trial)) {
    state.SkipWithError(("no BROAD data at " + trial.string()).c_str());
    return;
  }
  std::int64_t samples = 0;
  for (auto _ : state) {
    imu::hal::ReplayCsvReader reader(trial.string(), 1);
    BoardEstimator estimator(params_for(1));
    imu::hal::ReplayRow row;
    while (reader.next(row)) {
      benchmark::DoNotOptimize(estimator.update(std::span<const ImuSample>(row.sensors.data(), 1)));
      ++samples;
    }
  }
  state.SetItemsProcessed(samples);
}
BENCHMARK(BM_ReplayThroughput)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
