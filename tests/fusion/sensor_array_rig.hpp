// The synthetic boards the sensor-array tests run on: known rotations, lever arms, noise,
// per-sensor biases and injected faults, so every output can be compared with its truth.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <random>
#include <vector>

#include "fusion/lever_arm.hpp"
#include "fusion/rotation.hpp"
#include "fusion/sensor_array.hpp"
#include "tests/support/random_draws.hpp"

namespace imu::fusion::test_rig {

inline constexpr double kDt = 0.01;  // 100 Hz

// ---- A synthetic board ------------------------------------------------------------------------

struct Truth {
  double t_s = 0.0;
  Vec3 omega_radps = Vec3::Zero();    // board frame
  Vec3 alpha_radps2 = Vec3::Zero();   // board frame
  Vec3 f_origin_mps2 = Vec3::Zero();  // specific force at the origin, board frame
  Vec3 field_uT = Vec3::Zero();       // board frame
};

using MotionFn = std::function<Truth(double)>;

// ω(t) per axis a sine of its own frequency; α its exact derivative.
inline MotionFn smooth_motion(double amplitude_radps, double freq_hz) {
  return [=](double t) {
    Truth tr;
    tr.t_s = t;
    const Vec3 f{freq_hz, 1.3 * freq_hz, 0.7 * freq_hz};
    const Vec3 ph{0.0, 1.0, 2.0};
    const Vec3 amp{amplitude_radps, 0.7 * amplitude_radps, amplitude_radps};
    for (int i = 0; i < 3; ++i) {
      const double w = 2.0 * kPi * f[i];
      tr.omega_radps[i] = amp[i] * std::sin(w * t + ph[i]);
      tr.alpha_radps2[i] = amp[i] * w * std::cos(w * t + ph[i]);
    }
    tr.f_origin_mps2 = Vec3(0.5 * std::sin(0.5 * t), 0.3 * std::cos(0.35 * t), 9.7);
    tr.field_uT = Vec3(20.0 * std::cos(0.3 * t), 20.0 * std::sin(0.3 * t), -40.0);
    return tr;
  };
}

inline MotionFn at_rest() {
  return [](double t) {
    Truth tr;
    tr.t_s = t;
    tr.f_origin_mps2 = Vec3(0.3, -0.2, 9.79);
    tr.field_uT = Vec3(5.0, 20.0, -40.0);
    return tr;
  };
}

// The thesis board: 2×2 grid (m), each sensor turned differently on it.
inline constexpr std::array<std::array<double, 3>, 4> kThesisPositions{
    {{0.0, 0.0, 0.0}, {0.0254, 0.0, 0.0}, {0.0, 0.03556, 0.0}, {0.0254, 0.03556, 0.0}}};
inline constexpr std::array<std::array<double, 3>, 4> kRotationsDeg{
    {{0.0, 0.0, 0.0}, {90.0, 0.0, 0.0}, {-90.0, 0.0, 180.0}, {30.0, 20.0, -45.0}}};

struct Board {
  SensorArrayParams params;
  std::array<Vec3, kMaxSensors> gyro_bias = zero_vectors<kMaxSensors>();   // sensor axes
  std::array<Vec3, kMaxSensors> accel_bias = zero_vectors<kMaxSensors>();  // sensor axes
  std::array<Vec3, kMaxSensors> mag_bias = zero_vectors<kMaxSensors>();    // sensor axes
  bool noise = true;
};

// The first entries given, the rest zero.
inline std::array<Vec3, kMaxSensors> vectors(std::initializer_list<Vec3> first) {
  auto a = zero_vectors<kMaxSensors>();
  std::size_t i = 0;
  for (const Vec3& v : first) a[i++] = v;
  return a;
}

inline Board thesis_board(int n, bool rotated = true) {
  Board b;
  b.params.sensor_count = n;
  for (int k = 0; k < n; ++k) {
    const auto& p = kThesisPositions[static_cast<std::size_t>(k % 4)];
    const auto& r = kRotationsDeg[static_cast<std::size_t>(k % 4)];
    b.params.geometry[static_cast<std::size_t>(k)] = rotated ? sensor_geometry(Vec3(p[0], p[1], p[2]), r[0], r[1], r[2])
                                                             : sensor_geometry(Vec3(p[0], p[1], p[2]), 0.0, 0.0, 0.0);
  }
  return b;
}

// Board-frame relative biases β_k = R_k b_k − Σ w_j R_j b_j (equal weights unless noise differs).
inline std::array<Vec3, kMaxSensors> board_biases(const Board& b, const std::array<Vec3, kMaxSensors>& bias, Quantity q,
                                                  Vec3* common) {
  auto out = zero_vectors<kMaxSensors>();
  Vec3 mean = Vec3::Zero();
  double wsum = 0.0;
  for (int k = 0; k < b.params.sensor_count; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    const SensorNoise& nz = b.params.noise[uk];
    const double var =
        q == Quantity::gyro ? nz.gyro_var_radps2 : (q == Quantity::accel ? nz.accel_var_mps2sq : nz.field_var_uT2);
    out[uk] = b.params.geometry[uk].R_board_from_sensor * bias[uk];
    mean += out[uk] / var;
    wsum += 1.0 / var;
  }
  mean /= wsum;
  for (int k = 0; k < b.params.sensor_count; ++k) out[static_cast<std::size_t>(k)] -= mean;
  if (common != nullptr) *common = mean;
  return out;
}

class Rig {
 public:
  Rig(Board board, MotionFn motion, std::uint64_t seed = 1)
      : board_(without_stuck_test_if_noise_free(std::move(board))),
        motion_(std::move(motion)),
        rng_(seed),
        array_(board_.params) {}

  // Noise-free values of a steady motion repeat exactly: the stuck test would (rightly) fire.
  static Board without_stuck_test_if_noise_free(Board b) {
    if (!b.noise)
      b.params.gyro.stuck_sample_count = b.params.accel.stuck_sample_count = b.params.mag.stuck_sample_count = 0;
    return b;
  }

  using Samples = std::array<ImuSample, kMaxSensors>;
  using Fault = std::function<void(int cycle, Samples&)>;

  Samples measure(const Truth& tr) {
    Samples s{};
    for (int k = 0; k < board_.params.sensor_count; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      const SensorGeometry& g = board_.params.geometry[uk];
      const SensorNoise& nz = board_.params.noise[uk];
      const Mat3 Rt = g.R_board_from_sensor.transpose();
      const Vec3 f = tr.f_origin_mps2 + lever_arm_accel_mps2(tr.omega_radps, tr.alpha_radps2, g.position_m);
      s[uk].t_s = tr.t_s;
      s[uk].gyro_radps = Rt * tr.omega_radps + board_.gyro_bias[uk] + noise(nz.gyro_var_radps2);
      s[uk].accel_mps2 = Rt * f + board_.accel_bias[uk] + noise(nz.accel_var_mps2sq);
      s[uk].field_uT = Rt * tr.field_uT + board_.mag_bias[uk] + noise(nz.field_var_uT2);
      s[uk].has_gyro = s[uk].has_accel = s[uk].has_mag = true;
    }
    return s;
  }

  // One cycle; returns the output. `fault` may edit the samples first.
  BoardSample step(const Fault& fault = {}) {
    truth_ = motion_(static_cast<double>(cycle_) * kDt);
    samples_ = measure(truth_);
    if (fault) fault(cycle_, samples_);
    ++cycle_;
    last_ = array_.combine(
        std::span<const ImuSample>(samples_.data(), static_cast<std::size_t>(board_.params.sensor_count)));
    return last_;
  }

  const Truth& truth() const { return truth_; }
  const Samples& samples() const { return samples_; }
  SensorArray& array() { return array_; }
  const Board& board() const { return board_; }
  int cycle() const { return cycle_; }

 private:
  Vec3 noise(double var) {
    if (!board_.noise) return Vec3::Zero();
    const double s = std::sqrt(var);
    return s * imu::test::draw_vec3(normal_, rng_);
  }

  Board board_;
  MotionFn motion_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  SensorArray array_;
  Truth truth_;
  Samples samples_{};
  BoardSample last_;
  int cycle_ = 0;
};

inline double sigma_gyro() { return std::sqrt(kMpu9250Noise.gyro_var_radps2); }

// Running per-axis mean and variance of an error vector.
struct ErrorStats {
  Vec3 sum = Vec3::Zero();
  Vec3 sum_sq = Vec3::Zero();
  double reported_var_sum = 0.0;
  int n = 0;
  void add(const Vec3& e, double reported_var) {
    sum += e;
    sum_sq += e.cwiseProduct(e);
    reported_var_sum += reported_var;
    ++n;
  }
  Vec3 mean() const { return sum / n; }
  double var() const {  // mean over axes of the per-axis variance about the mean
    const Vec3 m = mean();
    return (sum_sq / n - m.cwiseProduct(m)).mean();
  }
  double rms() const { return std::sqrt((sum_sq / n).mean()); }
  double reported_var() const { return reported_var_sum / n; }
};

inline Board biased_board() {
  Board b = thesis_board(4);
  b.gyro_bias =
      vectors({Vec3(0.02, -0.01, 0.005), Vec3(-0.015, 0.03, 0.0), Vec3(0.0, 0.01, -0.02), Vec3(0.04, 0.0, 0.01)});
  return b;
}

// ---- Faults ----------------------------------------------------------------------------------

// A run with a fault on one sensor between two cycles; records what the tests assert on.
struct FaultRun {
  std::vector<BoardSample> out;
  std::vector<Truth> truth;
  std::vector<SensorHealth> health;  // of the faulty sensor
  std::vector<std::array<SensorState, 4>> states;
  Vec3 common_gyro = Vec3::Zero();
  Vec3 common_accel = Vec3::Zero();

  int first(int from, const std::function<bool(int)>& pred) const {
    for (int i = from; i < static_cast<int>(out.size()); ++i)
      if (pred(i)) return i;
    return -1;
  }
  Vec3 gyro_error(int i) const {
    return out[static_cast<std::size_t>(i)].gyro_radps - truth[static_cast<std::size_t>(i)].omega_radps - common_gyro;
  }
  // Largest per-axis gyro error over [a, b), in units of the reported σ.
  double max_gyro_error_sigmas(int a, int b) const {
    double m = 0.0;
    for (int i = a; i < b; ++i) {
      const double s = std::sqrt(out[static_cast<std::size_t>(i)].gyro_noise_var_radps2);
      m = std::max(m, gyro_error(i).cwiseAbs().maxCoeff() / s);
    }
    return m;
  }
  // Mean gyro error over [a, b).
  Vec3 mean_gyro_error(int a, int b) const {
    Vec3 s = Vec3::Zero();
    for (int i = a; i < b; ++i) s += gyro_error(i);
    return s / (b - a);
  }
};

inline FaultRun run_fault(Board b, const MotionFn& motion, int cycles, int sensor, const Rig::Fault& fault,
                          std::uint64_t seed = 17) {
  FaultRun r;
  board_biases(b, b.gyro_bias, Quantity::gyro, &r.common_gyro);
  board_biases(b, b.accel_bias, Quantity::accel, &r.common_accel);
  Rig rig(b, motion, seed);
  for (int i = 0; i < cycles; ++i) {
    r.out.push_back(rig.step(fault));
    r.truth.push_back(rig.truth());
    r.health.push_back(rig.array().health(sensor));
    std::array<SensorState, 4> st{};
    for (int k = 0; k < std::min(4, b.params.sensor_count); ++k)
      st[static_cast<std::size_t>(k)] = rig.array().sensor_state(k);
    r.states.push_back(st);
  }
  return r;
}

inline constexpr int kFaultStart = 500;  // 5 s: well after the warmup
inline constexpr int kFaultEnd = 1500;
inline constexpr int kCycles = 2200;

inline void print_latency(const char* what, int detect, int exclude, int readmit) {
  std::printf("  %-22s detected after %d samples, excluded after %d, readmitted %.2f s after recovery\n", what, detect,
              exclude, readmit < 0 ? -1.0 : readmit * kDt);
}

}  // namespace imu::fusion::test_rig
