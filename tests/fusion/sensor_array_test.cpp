// SensorArray against synthetic boards generated here: known rotations, lever arms, noise,
// per-sensor biases and injected faults, each compared with the ground truth it was built from.
#include "fusion/sensor_array.hpp"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <random>
#include <vector>

#include "fusion/lever_arm.hpp"
#include "fusion/rotation.hpp"
#include "fusion/sensor_voting.hpp"
#include "tests/support/random_draws.hpp"

namespace imu::fusion {
namespace {

constexpr double kDt = 0.01;  // 100 Hz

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
MotionFn smooth_motion(double amplitude_radps, double freq_hz) {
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

MotionFn at_rest() {
  return [](double t) {
    Truth tr;
    tr.t_s = t;
    tr.f_origin_mps2 = Vec3(0.3, -0.2, 9.79);
    tr.field_uT = Vec3(5.0, 20.0, -40.0);
    return tr;
  };
}

// The thesis board: 2×2 grid (m), each sensor turned differently on it.
constexpr std::array<std::array<double, 3>, 4> kThesisPositions{
    {{0.0, 0.0, 0.0}, {0.0254, 0.0, 0.0}, {0.0, 0.03556, 0.0}, {0.0254, 0.03556, 0.0}}};
constexpr std::array<std::array<double, 3>, 4> kRotationsDeg{
    {{0.0, 0.0, 0.0}, {90.0, 0.0, 0.0}, {-90.0, 0.0, 180.0}, {30.0, 20.0, -45.0}}};

struct Board {
  SensorArrayParams params;
  std::array<Vec3, kMaxSensors> gyro_bias = zero_vectors<kMaxSensors>();   // sensor axes
  std::array<Vec3, kMaxSensors> accel_bias = zero_vectors<kMaxSensors>();  // sensor axes
  std::array<Vec3, kMaxSensors> mag_bias = zero_vectors<kMaxSensors>();    // sensor axes
  bool noise = true;
};

// The first entries given, the rest zero.
std::array<Vec3, kMaxSensors> vectors(std::initializer_list<Vec3> first) {
  auto a = zero_vectors<kMaxSensors>();
  std::size_t i = 0;
  for (const Vec3& v : first) a[i++] = v;
  return a;
}

Board thesis_board(int n, bool rotated = true) {
  Board b;
  b.params.sensor_count = n;
  for (int k = 0; k < n; ++k) {
    const auto& p = kThesisPositions[static_cast<std::size_t>(k % 4)];
    const auto& r = kRotationsDeg[static_cast<std::size_t>(k % 4)];
    b.params.geometry[static_cast<std::size_t>(k)] =
        rotated ? sensor_geometry(Vec3(p[0], p[1], p[2]), r[0], r[1], r[2])
                : sensor_geometry(Vec3(p[0], p[1], p[2]), 0.0, 0.0, 0.0);
  }
  return b;
}

// Board-frame relative biases β_k = R_k b_k − Σ w_j R_j b_j (equal weights unless noise differs).
std::array<Vec3, kMaxSensors> board_biases(const Board& b, const std::array<Vec3, kMaxSensors>& bias,
                                           Quantity q, Vec3* common) {
  auto out = zero_vectors<kMaxSensors>();
  Vec3 mean = Vec3::Zero();
  double wsum = 0.0;
  for (int k = 0; k < b.params.sensor_count; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    const SensorNoise& nz = b.params.noise[uk];
    const double var = q == Quantity::gyro ? nz.gyro_var_radps2
                                           : (q == Quantity::accel ? nz.accel_var_mps2sq : nz.field_var_uT2);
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
      : board_(without_stuck_test_if_noise_free(std::move(board))), motion_(std::move(motion)),
        rng_(seed), array_(board_.params) {}

  // Noise-free values of a steady motion repeat exactly: the stuck test would (rightly) fire.
  static Board without_stuck_test_if_noise_free(Board b) {
    if (!b.noise) b.params.gyro.stuck_sample_count = b.params.accel.stuck_sample_count = b.params.mag.stuck_sample_count = 0;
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
    last_ = array_.combine(std::span<const ImuSample>(samples_.data(),
                                                      static_cast<std::size_t>(board_.params.sensor_count)));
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

double sigma_gyro() { return std::sqrt(kMpu9250Noise.gyro_var_radps2); }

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

// ---- Geometry --------------------------------------------------------------------------------

TEST(SensorArrayGeometry, RotationFollowsTheConfigConvention) {
  // R = Rz(yaw)·Ry(pitch)·Rx(roll): yaw 90° puts sensor x on board y, pitch 90° puts it on −z,
  // roll 90° puts sensor y on board z.
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 90, 0, 0).R_board_from_sensor * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-12);
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 0, 90, 0).R_board_from_sensor * Vec3::UnitX() + Vec3::UnitZ()).norm(), 1e-12);
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 0, 0, 90).R_board_from_sensor * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-12);
  // Composition order: yaw applied last (outermost).
  const Mat3 R = sensor_geometry(Vec3::Zero(), 90, 0, 90).R_board_from_sensor;
  EXPECT_LT((R * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-12);  // Rx: y→z, Rz leaves z
  EXPECT_LT((R * Vec3::UnitZ() - Vec3::UnitX()).norm(), 1e-12);  // Rx: z→−y, Rz: −y→x
}

TEST(SensorArrayGeometry, RotatedSensorsCombineExactly) {
  // Four sensors at the origin, each turned differently, no noise: every output equals the
  // board-frame truth.
  Board b = thesis_board(4);
  for (auto& g : b.params.geometry) g.position_m.setZero();
  b.noise = false;
  Rig rig(b, smooth_motion(2.0, 1.0));
  for (int i = 0; i < 300; ++i) {
    const BoardSample out = rig.step();
    ASSERT_TRUE(out.has_gyro && out.has_accel && out.has_mag);
    EXPECT_LT((out.gyro_radps - rig.truth().omega_radps).norm(), 1e-12);
    EXPECT_LT((out.accel_mps2 - rig.truth().f_origin_mps2).norm(), 1e-9);
    EXPECT_LT((out.field_uT - rig.truth().field_uT).norm(), 1e-10);
    EXPECT_EQ(out.gyro_sensor_mask, 0xFu);
    EXPECT_EQ(out.accel_sensor_mask, 0xFu);
    EXPECT_EQ(out.mag_sensor_mask, 0xFu);
  }
  for (int k = 0; k < 4; ++k) EXPECT_EQ(rig.array().sensor_state(k), SensorState::ok);
}

TEST(SensorArrayGeometry, ValidateRefusesBadParams) {
  SensorArrayParams p;
  EXPECT_EQ(validate(p), nullptr);
  p.sensor_count = 0;
  EXPECT_NE(validate(p), nullptr);
  p.sensor_count = 2;
  p.geometry[1].R_board_from_sensor(0, 0) = 2.0;  // not a rotation
  EXPECT_NE(validate(p), nullptr);
  p.geometry[1].R_board_from_sensor = Mat3::Identity();
  p.noise[1].gyro_var_radps2 = 0.0;
  EXPECT_NE(validate(p), nullptr);
  p.noise[1] = kMpu9250Noise;
  p.accel.reject_chi2 = -1.0;
  EXPECT_NE(validate(p), nullptr);
}

TEST(SensorArrayGeometry, DatasheetNoiseFigures) {
  // 0.01 °/s/√Hz and 300 µg/√Hz at 41 Hz.
  EXPECT_NEAR(kMpu9250Noise.gyro_var_radps2, std::pow(0.01 * kPi / 180.0, 2) * 41.0, 1e-15);
  EXPECT_NEAR(kMpu9250Noise.accel_var_mps2sq, std::pow(300e-6 * 9.80665, 2) * 41.0, 1e-12);
  EXPECT_NEAR(kMpu9250Noise.field_var_uT2, 0.36, 1e-12);
  // The thesis's gyro figure, 3.046e-6 (rad/s)², is the same density at 100 Hz.
  EXPECT_NEAR(sensor_noise_from_density(0.01, 300, 0.6, 100, 100).gyro_var_radps2, 3.046e-6, 1e-9);
}

// ---- Lever arms ------------------------------------------------------------------------------

const AngularAccelMethod kMethods[] = {AngularAccelMethod::gyro_derivative,
                                       AngularAccelMethod::accel_least_squares,
                                       AngularAccelMethod::joint};

TEST(SensorArrayLeverArm, ConstantSpinAboutZGivesTheOriginExactly) {
  // 5 rad/s about z: the off-centre sensors read up to ω²|r| = 1.1 m/s² of centripetal.
  const Vec3 omega(0.0, 0.0, 5.0);
  MotionFn spin = [&](double t) {
    Truth tr;
    tr.t_s = t;
    tr.omega_radps = omega;
    tr.f_origin_mps2 = Vec3(0.0, 0.0, kStandardGravity_mps2);
    tr.field_uT = Vec3(20.0, 0.0, -40.0);
    return tr;
  };
  for (const AngularAccelMethod m : kMethods) {
    Board b = thesis_board(4);
    b.noise = false;
    b.params.angular_accel_method = m;
    Rig rig(b, spin);
    for (int i = 0; i < 100; ++i) {
      const BoardSample out = rig.step();
      ASSERT_TRUE(out.has_accel);
      EXPECT_LT((out.accel_mps2 - rig.truth().f_origin_mps2).norm(), 1e-9) << "method " << static_cast<int>(m);
    }
    // Without the correction the average would be off by the centroid's centripetal term.
    Vec3 naive = Vec3::Zero();
    for (int k = 0; k < 4; ++k)
      naive += b.params.geometry[static_cast<std::size_t>(k)].R_board_from_sensor * rig.samples()[static_cast<std::size_t>(k)].accel_mps2 / 4.0;
    EXPECT_GT((naive - rig.truth().f_origin_mps2).norm(), 0.5);
  }
}

TEST(SensorArrayLeverArm, AngularAccelerationIsRemoved) {
  // ω ramps linearly (constant ω̇ on all axes): the tangential term ω̇×r is removed exactly
  // once the derivative has two samples of history (the least squares needs none).
  const Vec3 w0(0.5, 0.2, 1.0), alpha(3.0, -4.0, 20.0);
  MotionFn ramp = [&](double t) {
    Truth tr;
    tr.t_s = t;
    tr.omega_radps = w0 + alpha * t;
    tr.alpha_radps2 = alpha;
    tr.f_origin_mps2 = Vec3(0.2, -0.1, kStandardGravity_mps2);
    tr.field_uT = Vec3(20.0, 0.0, -40.0);
    return tr;
  };
  for (const AngularAccelMethod m : kMethods) {
    Board b = thesis_board(4);
    b.noise = false;
    b.params.angular_accel_method = m;
    Rig rig(b, ramp);
    for (int i = 0; i < 50; ++i) {
      const BoardSample out = rig.step();
      if (i < 2 && m == AngularAccelMethod::gyro_derivative) continue;
      EXPECT_LT((out.accel_mps2 - rig.truth().f_origin_mps2).norm(), 1e-9)
          << "method " << static_cast<int>(m) << " cycle " << i;
      EXPECT_LT((rig.array().angular_accel_radps2() - alpha).norm(), 1e-6);
    }
  }
}

TEST(SensorArrayLeverArm, BackwardDerivativeIsExactForQuadraticsWithUnevenSteps) {
  const std::array<double, 3> t{0.0, 0.012, 0.019};
  auto v = zero_vectors<3>();
  for (std::size_t i = 0; i < 3; ++i) v[i] = Vec3(1.0 + 2.0 * t[i] + 3.0 * t[i] * t[i], -t[i], 0.0);
  const RateDerivative d = backward_derivative(v, t, 1.0);
  ASSERT_TRUE(d.valid);
  EXPECT_NEAR(d.value.x(), 2.0 + 6.0 * t[2], 1e-9);
  EXPECT_NEAR(d.value.y(), -1.0, 1e-9);
  // Uniform steps: variance (1/4 + 4 + 9/4)/h² = 6.5/h².
  const std::array<double, 3> tu{0.0, 0.01, 0.02};
  EXPECT_NEAR(backward_derivative(v, tu, 1.0).var, 6.5e4, 1e-6);
}

TEST(SensorArrayLeverArm, CollinearPairFallsBackOnTheGyroForTheInvisibleAxis) {
  // Two sensors on the x axis cannot see ω̇ about x (ω̇×r = 0 for ω̇ ∥ r); the joint and the
  // accel-only solutions still solve, using the gyro derivative for that component.
  const Vec3 alpha(7.0, -2.0, 5.0);
  MotionFn ramp = [&](double t) {
    Truth tr;
    tr.t_s = t;
    tr.omega_radps = Vec3(0.1, 0.2, 0.3) + alpha * t;
    tr.alpha_radps2 = alpha;
    tr.f_origin_mps2 = Vec3(0.0, 0.0, 9.8);
    tr.field_uT = Vec3(20.0, 0.0, -40.0);
    return tr;
  };
  for (const AngularAccelMethod m : kMethods) {
    Board b = thesis_board(2);
    b.noise = false;
    b.params.angular_accel_method = m;
    Rig rig(b, ramp);
    for (int i = 0; i < 20; ++i) {
      const BoardSample out = rig.step();
      if (i < 2) continue;
      ASSERT_TRUE(out.has_accel);
      EXPECT_LT((out.accel_mps2 - rig.truth().f_origin_mps2).norm(), 1e-6) << static_cast<int>(m);
    }
  }
}

TEST(SensorArrayLeverArm, ClosedFormSolveMatchesTheFullNormalEquations) {
  // solve_origin_specific_force eliminates f in closed form; the answer must be the one the
  // full 6x6 weighted least squares (built here from its definition) gives, covariances too.
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % 7;
    const bool planar = trial % 2 == 0;
    auto z = zero_vectors<kMaxSensors>();
    auto r = zero_vectors<kMaxSensors>();
    std::array<double, kMaxSensors> var{};
    const std::uint32_t mask = trial % 5 == 0 ? ((1u << n) - 1u) & ~2u : (1u << n) - 1u;
    for (int k = 0; k < n; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      r[uk] = 0.03 * Vec3(u(rng), u(rng), planar ? 0.0 : u(rng));
      z[uk] = Vec3(0.3 * u(rng), 0.3 * u(rng), 9.8 + 0.3 * u(rng));
      var[uk] = 3.5e-4 * (1.0 + 0.5 * (u(rng) + 1.0));
    }
    const Vec3 prior(5.0 * u(rng), 5.0 * u(rng), 5.0 * u(rng));
    const double prior_var = trial % 3 == 0 ? 1e4 : 0.03;
    Mat6 info = Mat6::Zero();
    Vec6 rhs = Vec6::Zero();
    for (int k = 0; k < n; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      if ((mask & (1u << k)) == 0u) continue;
      Eigen::Matrix<double, 3, 6> H;
      H.leftCols<3>().setIdentity();
      H.rightCols<3>() << 0.0, r[uk].z(), -r[uk].y(), -r[uk].z(), 0.0, r[uk].x(), r[uk].y(), -r[uk].x(), 0.0;
      info += H.transpose() * H / var[uk];
      rhs += H.transpose() * z[uk] / var[uk];
    }
    info.bottomRightCorner<3, 3>().diagonal().array() += 1.0 / prior_var;
    rhs.tail<3>() += prior / prior_var;
    const Mat6 cov = info.inverse();
    const Vec6 x = cov * rhs;
    const OriginForceSolution sol = solve_origin_specific_force(
        std::span<const Vec3>(z.data(), static_cast<std::size_t>(n)),
        std::span<const Vec3>(r.data(), static_cast<std::size_t>(n)),
        std::span<const double>(var.data(), static_cast<std::size_t>(n)), mask, prior, prior_var);
    ASSERT_TRUE(sol.valid) << trial;
    EXPECT_LT((sol.specific_force_mps2 - x.head<3>()).norm(), 1e-9 * x.head<3>().norm()) << trial;
    EXPECT_LT((sol.angular_accel_radps2 - x.tail<3>()).norm(), 1e-8 * (1.0 + x.tail<3>().norm())) << trial;
    const Mat3 f_cov = cov.topLeftCorner<3, 3>();
    const Mat3 alpha_cov = cov.bottomRightCorner<3, 3>();
    EXPECT_LT((sol.specific_force_cov - f_cov).norm(), 1e-8 * f_cov.norm()) << trial;
    EXPECT_LT((sol.angular_accel_cov - alpha_cov).norm(), 1e-8 * alpha_cov.norm()) << trial;
  }
  // Collinear sensors without a prior: the rotation about their line is unobservable.
  const std::array<Vec3, 3> line_r{Vec3(0.0, 0.0, 0.0), Vec3(0.02, 0.0, 0.0), Vec3(0.05, 0.0, 0.0)};
  const std::array<Vec3, 3> line_z{Vec3(0.0, 0.0, 9.8), Vec3(0.0, 0.1, 9.8), Vec3(0.0, 0.25, 9.7)};
  const std::array<double, 3> line_var{3.5e-4, 3.5e-4, 3.5e-4};
  EXPECT_FALSE(solve_origin_specific_force(line_z, line_r, line_var, 7u, Vec3::Zero(), 0.0).valid);
  // With one, that component is the prior's.
  const OriginForceSolution with_prior =
      solve_origin_specific_force(line_z, line_r, line_var, 7u, Vec3(3.0, 0.0, 0.0), 0.01);
  ASSERT_TRUE(with_prior.valid);
  EXPECT_NEAR(with_prior.angular_accel_radps2.x(), 3.0, 1e-9);
  // No usable sensor.
  EXPECT_FALSE(solve_origin_specific_force(line_z, line_r, line_var, 0u, Vec3::Zero(), 0.01).valid);
}

struct MethodFigure {
  const char* name;
  AngularAccelMethod method;
  double lowpass_hz;
  double rms_rest = 0.0, rms_brisk = 0.0, reported_rest = 0.0;
};

double run_accel_rms(AngularAccelMethod m, double lowpass_hz, const MotionFn& motion, int cycles,
                     double* reported_var, double* empirical_var) {
  Board b = thesis_board(4);
  b.params.angular_accel_method = m;
  b.params.angular_accel_lowpass_hz = lowpass_hz;
  Rig rig(b, motion, 42);
  ErrorStats st;
  for (int i = 0; i < cycles; ++i) {
    const BoardSample out = rig.step();
    if (i < 100) continue;
    st.add(out.accel_mps2 - rig.truth().f_origin_mps2, out.accel_noise_var_mps2sq);
  }
  if (reported_var) *reported_var = st.reported_var();
  if (empirical_var) *empirical_var = st.rms() * st.rms();
  return st.rms();
}

TEST(SensorArrayLeverArm, CompareAngularAccelerationMethods) {
  // Specific-force error at the origin, noisy MPU-9250 sensors, two motions: a slowly turning
  // board and brisk motion (3 rad/s at 2 Hz: ω̇ up to 38 rad/s², ω⃛ ~ 500 rad/s³).
  std::array<MethodFigure, 4> figs{{{"gyro derivative (BDF2)", AngularAccelMethod::gyro_derivative, 0.0},
                                    {"gyro derivative, 10 Hz low-pass", AngularAccelMethod::gyro_derivative, 10.0},
                                    {"accelerometer least squares", AngularAccelMethod::accel_least_squares, 0.0},
                                    {"joint (default)", AngularAccelMethod::joint, 0.0}}};
  const double plain = std::sqrt(kMpu9250Noise.accel_var_mps2sq / 4.0);
  for (auto& f : figs) {
    double emp = 0.0;
    f.rms_rest = run_accel_rms(f.method, f.lowpass_hz, smooth_motion(0.2, 0.3), 3000, &f.reported_rest, &emp);
    f.rms_brisk = run_accel_rms(f.method, f.lowpass_hz, smooth_motion(3.0, 2.0), 3000, nullptr, nullptr);
    std::printf("  %-34s rms error slow %.5f  brisk %.5f m/s^2   (sigma/sqrt(4) = %.5f)\n", f.name,
                f.rms_rest, f.rms_brisk, plain);
  }
  const MethodFigure& deriv = figs[0];
  const MethodFigure& lowpass = figs[1];
  const MethodFigure& ls = figs[2];
  const MethodFigure& joint = figs[3];
  // Slow motion: the gyro derivative costs little noise; the accelerometers' own ω̇ (lever
  // arms of centimetres) is much noisier.
  EXPECT_LT(deriv.rms_rest, 1.05 * plain);
  EXPECT_GT(ls.rms_rest, 1.2 * deriv.rms_rest);
  // Brisk motion: lag hurts — the low-pass is far worse than the raw derivative.
  EXPECT_GT(lowpass.rms_brisk, 2.0 * deriv.rms_brisk);
  // The joint solution is at least as good as the better of the two everywhere.
  EXPECT_LT(joint.rms_rest, 1.02 * std::min(deriv.rms_rest, ls.rms_rest));
  EXPECT_LT(joint.rms_brisk, 1.02 * std::min(deriv.rms_brisk, ls.rms_brisk));
  // And its reported variance describes its error (slow motion, white noise only).
  EXPECT_NEAR(joint.reported_rest / (joint.rms_rest * joint.rms_rest), 1.0, 0.05);
}

// ---- Noise weights ---------------------------------------------------------------------------

TEST(SensorArrayNoise, CombinedVarianceIsSigmaSquaredOverN) {
  const int cycles = 20000;
  std::array<double, 5> gyro_var{}, accel_var{};
  for (int n = 1; n <= 4; ++n) {
    Board b = thesis_board(n);
    Rig rig(b, at_rest(), 100 + static_cast<std::uint64_t>(n));
    ErrorStats g, a;
    for (int i = 0; i < cycles; ++i) {
      const BoardSample out = rig.step();
      ASSERT_TRUE(out.has_gyro && out.has_accel);
      if (i < 100) continue;
      g.add(out.gyro_radps - rig.truth().omega_radps, out.gyro_noise_var_radps2);
      a.add(out.accel_mps2 - rig.truth().f_origin_mps2, out.accel_noise_var_mps2sq);
    }
    gyro_var[static_cast<std::size_t>(n)] = g.var();
    accel_var[static_cast<std::size_t>(n)] = a.var();
    const double nominal_g = kMpu9250Noise.gyro_var_radps2 / n;
    const double nominal_a = kMpu9250Noise.accel_var_mps2sq / n;
    std::printf("  N=%d gyro var %.4g (sigma^2/N %.4g, reported %.4g)  accel var %.4g (sigma^2/N %.4g, reported %.4g)\n",
                n, g.var(), nominal_g, g.reported_var(), a.var(), nominal_a, a.reported_var());
    EXPECT_NEAR(g.var() / nominal_g, 1.0, 0.04) << n;
    EXPECT_NEAR(g.reported_var() / g.var(), 1.0, 0.04) << n;
    // The accelerometer also carries the ω̇ estimate's share: the output is at the origin
    // (sensor 0, a corner), 2.2 cm from the sensors' centroid.
    EXPECT_NEAR(a.var() / nominal_a, 1.0, 0.08) << n;
    EXPECT_NEAR(a.reported_var() / a.var(), 1.0, 0.05) << n;
    EXPECT_LT(rig.array().state().noise_scale[0], 1.05);
  }
  std::printf("  variance ratio 1->4 sensors: gyro %.3f accel %.3f (ideal 0.25)\n", gyro_var[4] / gyro_var[1],
              accel_var[4] / accel_var[1]);
  EXPECT_NEAR(gyro_var[4] / gyro_var[1], 0.25, 0.015);
  EXPECT_NEAR(accel_var[4] / accel_var[1], 0.25, 0.02);
}

TEST(SensorArrayNoise, UnequalSensorsAreWeightedByInverseVariance) {
  Board b = thesis_board(4);
  const double base = kMpu9250Noise.gyro_var_radps2;
  for (int k = 0; k < 4; ++k) {
    const double f = std::pow(2.0, k);  // 1, 2, 4, 8
    b.params.noise[static_cast<std::size_t>(k)].gyro_var_radps2 = base * f;
    b.params.noise[static_cast<std::size_t>(k)].field_var_uT2 = 0.36 * f;
  }
  Rig rig(b, at_rest(), 7);
  ErrorStats g, m;
  for (int i = 0; i < 20000; ++i) {
    const BoardSample out = rig.step();
    if (i < 100) continue;
    g.add(out.gyro_radps - rig.truth().omega_radps, out.gyro_noise_var_radps2);
    m.add(out.field_uT - rig.truth().field_uT, out.field_noise_var_uT2);
  }
  const double expected = base / (1.0 + 0.5 + 0.25 + 0.125);  // 1/Σ(1/σ²); the plain mean: 0.94·base
  EXPECT_NEAR(g.var() / expected, 1.0, 0.04);
  EXPECT_NEAR(g.reported_var() / expected, 1.0, 0.03);
  EXPECT_NEAR(m.var() / (0.36 / 1.875), 1.0, 0.04);
}

// ---- Per-sensor biases -----------------------------------------------------------------------

Board biased_board() {
  Board b = thesis_board(4);
  b.gyro_bias = vectors({Vec3(0.02, -0.01, 0.005), Vec3(-0.015, 0.03, 0.0), Vec3(0.0, 0.01, -0.02),
                 Vec3(0.04, 0.0, 0.01)});
  return b;
}

TEST(SensorArrayBias, RelativeGyroBiasesAreLearnedAndTheOutputAveragesNoise) {
  Board b = biased_board();
  Vec3 common;
  const auto beta = board_biases(b, b.gyro_bias, Quantity::gyro, &common);
  Rig rig(b, smooth_motion(1.0, 0.5), 3);
  ErrorStats st;
  for (int i = 0; i < 3000; ++i) {
    const BoardSample out = rig.step();
    if (i < 1000) continue;
    st.add(out.gyro_radps - rig.truth().omega_radps - common, out.gyro_noise_var_radps2);
  }
  const double sigma_n = sigma_gyro() / 2.0;
  // The output's bias is the common (weighted mean) bias, its noise σ/√N.
  EXPECT_LT(st.mean().cwiseAbs().maxCoeff(), 4.0 * sigma_n / std::sqrt(st.n));
  EXPECT_NEAR(std::sqrt(st.var()) / sigma_n, 1.0, 0.03);
  for (int k = 0; k < 4; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::gyro) - beta[uk]).norm(), 1e-4) << k;
    // Per-sensor bias = EKF common bias (rotated to the sensor) + relative bias.
    EXPECT_LT((rig.array().gyro_bias_sensor_radps(k, common) - b.gyro_bias[uk]).norm(), 1e-4) << k;
    EXPECT_EQ(rig.array().sensor_state(k), SensorState::ok);
  }
  // The constraint: the weighted mean of the relative biases is zero.
  Vec3 mean = Vec3::Zero();
  for (int k = 0; k < 4; ++k) mean += rig.array().relative_bias_board(k, Quantity::gyro) / 4.0;
  EXPECT_LT(mean.norm(), 1e-12);
}

TEST(SensorArrayBias, RelativeBiasesKeepTheOneOverSqrtNGainWhenSensorsComeAndGo) {
  // Every sensor misses 20 % of its gyro samples at random. A plain average then jumps between
  // the biases of whichever sensors are present; with the relative biases removed the output
  // stays at the common bias and its noise follows the number of sensors present.
  Board b = biased_board();
  Vec3 common;
  board_biases(b, b.gyro_bias, Quantity::gyro, &common);
  Rig rig(b, smooth_motion(1.0, 0.5), 11);
  std::mt19937_64 drop_rng(5);
  std::bernoulli_distribution drop(0.2);
  ErrorStats ours, plain;
  double expected_var = 0.0;
  int expected_n = 0;
  for (int i = 0; i < 6000; ++i) {
    const BoardSample out = rig.step([&](int cycle, Rig::Samples& s) {
      if (cycle < 200) return;  // a clean start
      for (int k = 0; k < 4; ++k) s[static_cast<std::size_t>(k)].has_gyro = !drop(drop_rng);
    });
    if (i < 1000 || !out.has_gyro) continue;
    Vec3 avg = Vec3::Zero();
    int present = 0;
    for (int k = 0; k < 4; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      if (!rig.samples()[uk].has_gyro) continue;
      avg += b.params.geometry[uk].R_board_from_sensor * rig.samples()[uk].gyro_radps;
      ++present;
    }
    avg /= present;
    const Vec3 truth = rig.truth().omega_radps + common;
    ours.add(out.gyro_radps - truth, out.gyro_noise_var_radps2);
    plain.add(avg - truth, 0.0);
    expected_var += kMpu9250Noise.gyro_var_radps2 / present;
    ++expected_n;
    EXPECT_EQ(std::popcount(out.gyro_sensor_mask), present);
  }
  expected_var /= expected_n;
  std::printf("  with 20%% dropouts: error std ours %.3g, plain average %.3g, ideal %.3g rad/s\n",
              std::sqrt(ours.rms() * ours.rms()), plain.rms(), std::sqrt(expected_var));
  EXPECT_NEAR(ours.rms() * ours.rms() / expected_var, 1.0, 0.05);
  EXPECT_NEAR(ours.reported_var() / expected_var, 1.0, 0.03);
  EXPECT_GT(plain.rms(), 3.0 * ours.rms());
  for (int k = 0; k < 4; ++k) EXPECT_NE(rig.array().sensor_state(k), SensorState::excluded);
}

TEST(SensorArrayBias, LargeTurnOnBiasesAreLearnedNotVotedOut) {
  // Uncalibrated MPU-9250 gyros: up to ±5 °/s each (hundreds of σ apart).
  Board b = thesis_board(4);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-deg_to_rad(5.0), deg_to_rad(5.0));
  for (int k = 0; k < 4; ++k) b.gyro_bias[static_cast<std::size_t>(k)] = Vec3(u(rng), u(rng), u(rng));
  const auto beta = board_biases(b, b.gyro_bias, Quantity::gyro, nullptr);
  Rig rig(b, smooth_motion(1.0, 0.5), 4);
  for (int i = 0; i < 1000; ++i) {
    const BoardSample out = rig.step();
    ASSERT_EQ(out.gyro_sensor_mask, 0xFu) << "cycle " << i;
  }
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(rig.array().health(k).channel[0].rejections, 0u);
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::gyro) - beta[static_cast<std::size_t>(k)]).norm(), 2e-4);
  }
}

TEST(SensorArrayBias, AccelerometerRelativeBiasesAreLearnedAtRest) {
  Board b = thesis_board(4);
  b.accel_bias = vectors({Vec3(0.05, -0.03, 0.02), Vec3(-0.02, 0.04, -0.06), Vec3(0.0, 0.0, 0.08), Vec3(0.03, 0.01, 0.0)});
  Vec3 common;
  const auto beta = board_biases(b, b.accel_bias, Quantity::accel, &common);
  Rig rig(b, at_rest(), 21);
  for (int i = 0; i < 4000; ++i) rig.step();
  for (int k = 0; k < 4; ++k)
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::accel) - beta[static_cast<std::size_t>(k)]).norm(), 1.5e-3) << k;
  // Dropping a sensor does not move the output: compare means with and without sensor 3.
  ErrorStats all, without;
  for (int i = 0; i < 1000; ++i) {
    const bool drop = (i / 100) % 2 == 1;
    const BoardSample out = rig.step([&](int, Rig::Samples& s) { s[3].has_accel = !drop; });
    (drop ? without : all).add(out.accel_mps2 - rig.truth().f_origin_mps2 - common, 0.0);
  }
  const double sem = std::sqrt(kMpu9250Noise.accel_var_mps2sq / 3.0 / 500.0);
  EXPECT_LT((all.mean() - without.mean()).cwiseAbs().maxCoeff(), 5.0 * sem);
  // ... while a plain average would have moved by β_3 / 3.
  EXPECT_GT(beta[3].cwiseAbs().maxCoeff() / 3.0, 10.0 * sem);
}

TEST(SensorArrayNoise, MeasuredNoiseScaleFollowsNoisierSensors) {
  // The sensors are twice as noisy (variance) as their figures say: the inter-sensor residuals
  // show it, the reported variance follows, and the thresholds widen so nothing is voted out.
  Board b = thesis_board(4);
  Rig rig(b, smooth_motion(0.5, 0.3), 8);
  Board truth_board = b;
  for (auto& n : truth_board.params.noise) {
    n.gyro_var_radps2 *= 2.0;
    n.accel_var_mps2sq *= 2.0;
  }
  Rig noisy(truth_board, smooth_motion(0.5, 0.3), 8);  // generates the samples
  SensorArray array(b.params);                          // believes the datasheet
  ErrorStats g;
  for (int i = 0; i < 6000; ++i) {
    noisy.step();
    const BoardSample out = array.combine(std::span<const ImuSample>(noisy.samples().data(), 4));
    if (i < 4000) continue;
    g.add(out.gyro_radps - noisy.truth().omega_radps, out.gyro_noise_var_radps2);
  }
  EXPECT_NEAR(array.state().noise_scale[0], 2.0, 0.15);
  EXPECT_NEAR(g.reported_var() / g.var(), 1.0, 0.1);
  std::uint32_t rejections = 0;
  for (int k = 0; k < 4; ++k) {
    rejections += array.health(k).channel[0].rejections;
    EXPECT_EQ(array.sensor_state(k), SensorState::ok);
  }
  EXPECT_LE(rejections, 5u);
}

// ---- The vote on its own ---------------------------------------------------------------------

std::array<VoteCandidate, kMaxSensors> candidates(std::initializer_list<Vec3> values, double var) {
  std::array<VoteCandidate, kMaxSensors> c{};
  std::size_t i = 0;
  for (const Vec3& v : values) {
    c[i].value = v;
    c[i].var = var;
    c[i].eligible = true;
    ++i;
  }
  return c;
}

TEST(SensorVoting, OutlierAmongFourIsDroppedAndTheRestKept) {
  // A 10σ outlier also pulls the others' leave-one-out residuals by 10σ/3; only it goes.
  auto c = candidates({Vec3(0, 0, 0), Vec3(0.5, 0, 0), Vec3(0, -0.5, 0), Vec3(10, 0, 0)}, 1.0);
  const VoteResult r = vote(c, VoteParams{});
  EXPECT_EQ(r.outcome[3], VoteOutcome::rejected);
  EXPECT_EQ(r.included_mask, 0x7u);
  EXPECT_LT((r.consensus - Vec3(0.5 / 3, -0.5 / 3, 0)).norm(), 1e-12);
  EXPECT_NEAR(r.consensus_var, 1.0 / 3.0, 1e-12);
  // Two bad ones of five: both go, worst first.
  auto c5 = candidates({Vec3(0, 0, 0), Vec3(0.3, 0, 0), Vec3(0, 0.3, 0), Vec3(12, 0, 0), Vec3(0, 0, -8)}, 1.0);
  const VoteResult r5 = vote(c5, VoteParams{});
  EXPECT_EQ(r5.included_mask, 0x7u);
  // A floor on the residual keeps a statistically large but physically small one in.
  VoteParams floor;
  floor.tolerance = 20.0;
  EXPECT_EQ(vote(c, floor).included_mask, 0xFu);
}

TEST(SensorVoting, TwoCandidatesAreOnlyBlamedOnEvidence) {
  const double var = 1.0;
  auto c = candidates({Vec3(0, 0, 0), Vec3(0, 0, 9)}, var);  // χ² = 81/2 > 25
  // No evidence: both stay, flagged ambiguous; the variance covers either being wrong.
  VoteResult r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x3u);
  EXPECT_EQ(r.outcome[0], VoteOutcome::ambiguous);
  EXPECT_NEAR(r.ambiguity_var, 0.5 * (0.25 + 0.25) * 81.0 / 3.0, 1e-12);
  // A jump in sensor 1's own history: it is blamed.
  c[0].jump_chi2 = 1.0;
  c[1].jump_chi2 = 60.0;
  r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x1u);
  EXPECT_EQ(r.outcome[1], VoteOutcome::rejected);
  // Both jump (a shock): no attribution by rule 1; a record of rejections decides.
  c[0].jump_chi2 = 50.0;
  c[0].suspect = true;
  r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x2u);
}

// ---- Saving and restoring --------------------------------------------------------------------

TEST(SensorArrayState, RestoredStateContinuesIdentically) {
  Board b = biased_board();
  Rig rig(b, smooth_motion(1.0, 0.5), 13);
  for (int i = 0; i < 500; ++i) {
    rig.step([](int cycle, Rig::Samples& s) {
      if (cycle % 37 == 0) s[2].gyro_radps.x() += 1.0;  // some history in the health too
    });
  }
  SensorArray copy(b.params);
  copy.set_state(rig.array().state());
  for (int i = 0; i < 300; ++i) {
    const BoardSample a = rig.step();
    const BoardSample c = copy.combine(std::span<const ImuSample>(rig.samples().data(), 4));
    ASSERT_EQ(a.gyro_radps, c.gyro_radps);
    ASSERT_EQ(a.accel_mps2, c.accel_mps2);
    ASSERT_EQ(a.field_uT, c.field_uT);
    ASSERT_EQ(a.gyro_noise_var_radps2, c.gyro_noise_var_radps2);
    ASSERT_EQ(a.gyro_sensor_mask, c.gyro_sensor_mask);
  }
  SensorArray fresh(b.params);
  fresh.set_state(rig.array().state());
  fresh.reset();
  EXPECT_EQ(fresh.state().cycles, 0u);
  EXPECT_EQ(fresh.sensor_state(0), SensorState::missing);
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

FaultRun run_fault(Board b, const MotionFn& motion, int cycles, int sensor, const Rig::Fault& fault,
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
    for (int k = 0; k < std::min(4, b.params.sensor_count); ++k) st[static_cast<std::size_t>(k)] = rig.array().sensor_state(k);
    r.states.push_back(st);
  }
  return r;
}

constexpr int kFaultStart = 500;  // 5 s: well after the warmup
constexpr int kFaultEnd = 1500;
constexpr int kCycles = 2200;

void print_latency(const char* what, int detect, int exclude, int readmit) {
  std::printf("  %-22s detected after %d samples, excluded after %d, readmitted %.2f s after recovery\n", what,
              detect, exclude, readmit < 0 ? -1.0 : readmit * kDt);
}

TEST(SensorArrayFaults, StuckGyroIsExcludedAndReadmitted) {
  // Registers freeze at the last value while the board keeps moving slowly.
  Board b = biased_board();
  Vec3 frozen = Vec3::Zero();
  const FaultRun r = run_fault(b, smooth_motion(0.3, 0.3), kCycles, 2, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart - 1) frozen = s[2].gyro_radps;
    if (c >= kFaultStart && c < kFaultEnd) s[2].gyro_radps = frozen;
  });
  const int detect = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state != SensorState::ok; });
  const int excluded = r.first(kFaultStart, [&](int i) {
    const ChannelHealth& h = r.health[static_cast<std::size_t>(i)].channel[0];
    return h.state == SensorState::excluded && h.fault == FaultKind::stuck;
  });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(detect, 0);
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("stuck gyro (moving)", detect - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  // Ten identical samples = the first frozen one and nine repeats of it.
  EXPECT_LE(excluded - kFaultStart, 9);
  EXPECT_EQ(r.out[static_cast<std::size_t>(excluded)].gyro_sensor_mask & 0x4u, 0u);
  // The readmission time, after the residual mean has decayed from the stuck period.
  EXPECT_GE(readmit - kFaultEnd, static_cast<int>(1.0 / kDt));
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.5 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
  for (int k : {0, 1, 3}) EXPECT_EQ(r.states.back()[static_cast<std::size_t>(k)], SensorState::ok);
}

TEST(SensorArrayFaults, StuckSensorAtRestIsFoundByRepeats) {
  // At rest a frozen value agrees with the others; only the repeats give it away.
  Board b = biased_board();
  Vec3 frozen = Vec3::Zero();
  const FaultRun r = run_fault(b, at_rest(), 1000, 1, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) frozen = s[1].accel_mps2;
    if (c >= kFaultStart) s[1].accel_mps2 = frozen;
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[1].fault == FaultKind::stuck; });
  ASSERT_GE(excluded, 0);
  EXPECT_EQ(excluded - kFaultStart, 9);
  EXPECT_EQ(r.out.back().accel_sensor_mask, 0xDu);
  EXPECT_EQ(r.states.back()[1], SensorState::excluded);
}

TEST(SensorArrayFaults, SmallGyroBiasStepIsFoundByTheResidualMean) {
  // A step of 3.5 σ (single samples mostly pass the 5 σ test) on one axis.
  Board b = biased_board();
  const double step = 3.5 * sigma_gyro();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[1].gyro_radps.y() += step;
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("small gyro bias step", excluded - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_LE(excluded - kFaultStart, 40);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(2.0 / kDt));
  // Before detection the faulty sensor moved the output by at most its weight times the step;
  // after exclusion nothing remains of it.
  const Vec3 before = r.mean_gyro_error(kFaultStart - 200, kFaultStart);
  const Vec3 after = r.mean_gyro_error(excluded + 1, excluded + 201);
  EXPECT_LT((after - before).norm(), 4.0 * sigma_gyro() / std::sqrt(3.0 * 200.0));
  // While undetected the sensor pulls the output by its weight times the step; the output
  // steps back by that much at the exclusion (means over the detection window and after).
  const Vec3 during = r.mean_gyro_error(kFaultStart, excluded);
  const double jump = (during - after).norm();
  std::printf("  small bias step %.2g rad/s: output step at exclusion %.2g rad/s (weight x step %.2g, "
              "noise sigma/2 %.2g)\n", step, jump, step / 4.0, sigma_gyro() / 2);
  EXPECT_LT(jump, step / 4.0 + 4.0 * sigma_gyro() / 2.0 / std::sqrt(excluded - kFaultStart));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.5);
}

TEST(SensorArrayFaults, LargeGyroBiasStepIsRejectedFromItsFirstSample) {
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 3, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[3].gyro_radps += Vec3(0.05, -0.03, 0.0);
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("large gyro bias step", 0, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask & 0x8u, 0u);  // never fused
  EXPECT_LE(excluded - kFaultStart, 2);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.5 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
  EXPECT_EQ(r.health.back().channel[0].exclusions, 1u);
}

TEST(SensorArrayFaults, SpikesAreRejectedThenTheSensorExcluded) {
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 0, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd && (c - kFaultStart) % 7 == 0) s[0].gyro_radps.z() += 0.3;
  });
  const int rejected = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].rejections > 0; });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("gyro spikes (1 in 7)", rejected - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(rejected, kFaultStart);  // the first spike itself
  EXPECT_EQ(excluded, kFaultStart + 14);  // the third
  EXPECT_EQ(r.health[static_cast<std::size_t>(excluded)].channel[0].fault, FaultKind::outlier);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.2 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayFaults, DropoutLeavesNoStepEvenWithLargeRelativeBias) {
  Board b = biased_board();
  b.gyro_bias[2] = Vec3(0.1, -0.08, 0.06);  // far from the others
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 2, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[2].has_gyro = s[2].has_accel = s[2].has_mag = false;
  });
  const int missing = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::missing; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::ok; });
  ASSERT_GE(missing, 0);
  ASSERT_GE(readmit, 0);
  print_latency("dropout", 0, missing - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask, 0xBu);  // out of the mask at once
  EXPECT_EQ(missing - kFaultStart, 10);                  // missing_timeout_s
  EXPECT_EQ(r.health[kFaultEnd].channel[0].state, SensorState::excluded);  // probation
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.1 / kDt));
  // No step at either transition: the mean error over 100 samples either side agrees.
  for (const int edge : {kFaultStart, readmit}) {
    const Vec3 d = r.mean_gyro_error(edge, edge + 100) - r.mean_gyro_error(edge - 100, edge);
    std::printf("  dropout edge at %d: output mean moved %.2g rad/s (plain average would: %.2g)\n", edge, d.norm(),
                (b.params.geometry[2].R_board_from_sensor * b.gyro_bias[2] - r.common_gyro).norm() / 3.0);
    EXPECT_LT(d.norm(), 5.0 * sigma_gyro() / std::sqrt(3.0 * 100.0));
  }
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayFaults, AccelerometerSpikeAndMagnetometerStepOnAMovingBoard) {
  // Lever arms active (brisk motion); sensor 1's accelerometer spikes, its magnetometer steps.
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(2.0, 1.0), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) {
      if ((c - kFaultStart) % 5 == 0) s[1].accel_mps2.x() += 1.0;
      s[1].field_uT.y() += 6.0;
    }
  });
  const int acc_excl = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[1].state == SensorState::excluded; });
  const int mag_excl = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[2].state == SensorState::excluded; });
  ASSERT_GE(acc_excl, 0);
  ASSERT_GE(mag_excl, 0);
  EXPECT_EQ(acc_excl, kFaultStart + 10);
  EXPECT_LE(mag_excl - kFaultStart, 3);
  print_latency("accel spikes (1 in 5)", 0, acc_excl - kFaultStart, -1);
  print_latency("mag step 6 uT", 0, mag_excl - kFaultStart, -1);
  double worst_acc = 0.0, worst_mag = 0.0;
  for (int i = kFaultStart - 100; i < kFaultEnd; ++i) {
    const BoardSample& o = r.out[static_cast<std::size_t>(i)];
    worst_acc = std::max(worst_acc, (o.accel_mps2 - r.truth[static_cast<std::size_t>(i)].f_origin_mps2 - r.common_accel).cwiseAbs().maxCoeff() / std::sqrt(o.accel_noise_var_mps2sq));
    worst_mag = std::max(worst_mag, (o.field_uT - r.truth[static_cast<std::size_t>(i)].field_uT).cwiseAbs().maxCoeff() / std::sqrt(o.field_noise_var_uT2));
  }
  EXPECT_LT(worst_acc, 5.0);
  EXPECT_LT(worst_mag, 5.0);
  EXPECT_EQ(r.health.back().channel[0].state, SensorState::ok);  // its gyro was never at fault
}

TEST(SensorArrayFaults, SensorFirstSeenLateLearnsBeforeItIsFused) {
  Board b = biased_board();
  b.gyro_bias[3] = Vec3(0.08, 0.05, -0.07);
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), 1200, 3, [&](int c, Rig::Samples& s) {
    if (c < kFaultStart) s[3].has_gyro = s[3].has_accel = s[3].has_mag = false;
  });
  EXPECT_EQ(r.health[kFaultStart].channel[0].state, SensorState::excluded);
  EXPECT_EQ(r.health[kFaultStart].channel[0].fault, FaultKind::learning);
  const int fused = r.first(kFaultStart, [&](int i) { return (r.out[static_cast<std::size_t>(i)].gyro_sensor_mask & 0x8u) != 0u; });
  ASSERT_GE(fused, 0);
  EXPECT_LE(fused - kFaultStart, static_cast<int>(1.6 / kDt));
  const Vec3 d = r.mean_gyro_error(fused, fused + 100) - r.mean_gyro_error(fused - 100, fused);
  EXPECT_LT(d.norm(), 5.0 * sigma_gyro() / std::sqrt(3.0 * 100.0));
}

TEST(SensorArrayFaults, BiasStepThatStaysIsRelearnedAndReadmitted) {
  Board b = biased_board();
  b.params.relearn_after_s = 3.0;
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), 1500, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart) s[1].gyro_radps += Vec3(0.0, 0.02, 0.0);
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  ASSERT_GE(excluded, 0);
  const int readmit = r.first(excluded, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(readmit, 0);
  EXPECT_GE(readmit - excluded, static_cast<int>(3.0 / kDt));
  EXPECT_LE(readmit - excluded, static_cast<int>(5.0 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, 1500), 5.0);
}

// ---- Two sensors, one sensor ---------------------------------------------------------------

Board two_sensor_board() {
  Board b = thesis_board(2);
  b.gyro_bias = vectors({Vec3(0.01, -0.02, 0.005), Vec3(-0.01, 0.0, 0.02)});
  return b;
}

TEST(SensorArrayTwoSensors, SpikeIsAttributedByItsOwnHistory) {
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), 1000, 1, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) s[1].gyro_radps.x() += 0.2;
  });
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask, 0x1u);
  EXPECT_EQ(r.health[kFaultStart].channel[0].state, SensorState::suspect);
  EXPECT_EQ(r.health[kFaultStart].channel[0].fault, FaultKind::outlier);
  EXPECT_EQ(r.states[kFaultStart][0], SensorState::ok);
  EXPECT_EQ(r.states.back()[1], SensorState::ok);  // a single spike does not exclude
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, 1000), 5.0);
}

TEST(SensorArrayTwoSensors, LargeStepIsAttributedAtItsOnsetAndExcluded) {
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[1].gyro_radps.z() -= 0.05;
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  EXPECT_EQ(excluded, kFaultStart + 2);
  EXPECT_EQ(r.states[kFaultStart + 100][0], SensorState::ok);
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayTwoSensors, SlowDriftIsAmbiguousAndWidensTheVariance) {
  // Sensor 1 drifts by 0.03 rad/s over 10 s: no jump, no record — neither can be blamed.
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), 2000, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart) s[1].gyro_radps.y() += 0.03 * std::min(1.0, (c - kFaultStart) * kDt / 10.0);
  });
  const int ambiguous = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].fault == FaultKind::disagreement; });
  ASSERT_GE(ambiguous, 0);
  EXPECT_EQ(r.states.back()[0], SensorState::suspect);
  EXPECT_EQ(r.states.back()[1], SensorState::suspect);
  EXPECT_EQ(r.out.back().gyro_sensor_mask, 0x3u);
  // The output is off by half the drift, and says so: its normalised error stays bounded.
  double worst_nees = 0.0;
  for (int i = kFaultStart; i < 2000; ++i) {
    const Vec3 e = r.gyro_error(i);
    worst_nees = std::max(worst_nees, e.squaredNorm() / (3.0 * r.out[static_cast<std::size_t>(i)].gyro_noise_var_radps2));
  }
  EXPECT_GT(r.gyro_error(1999).norm(), 0.01);
  EXPECT_LT(worst_nees, 12.0);
}

TEST(SensorArrayOneSensor, DropoutThenImmediateReturn) {
  Board b = thesis_board(1);
  const FaultRun r = run_fault(b, smooth_motion(0.5, 0.3), 1000, 0, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultStart + 50) s[0].has_gyro = s[0].has_accel = s[0].has_mag = false;
  });
  EXPECT_FALSE(r.out[kFaultStart].has_gyro);
  EXPECT_EQ(r.health[kFaultStart + 20].state, SensorState::missing);
  EXPECT_TRUE(r.out[kFaultStart + 50].has_gyro);  // nothing to compare with: back at once
  EXPECT_EQ(r.health[kFaultStart + 50].state, SensorState::ok);
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart + 50, 1000), 5.0);
}

TEST(SensorArrayOneSensor, StuckIsStillDetected) {
  Board b = thesis_board(1);
  Vec3 frozen;
  const FaultRun r = run_fault(b, smooth_motion(0.5, 0.3), 800, 0, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) frozen = s[0].gyro_radps;
    if (c >= kFaultStart && c < 600) s[0].gyro_radps = frozen;
  });
  EXPECT_FALSE(r.out[kFaultStart + 9].has_gyro);
  EXPECT_EQ(r.health[kFaultStart + 9].channel[0].fault, FaultKind::stuck);
  EXPECT_FALSE(r.out[600 + static_cast<int>(0.9 / kDt)].has_gyro);  // recovery_time_s of good values first
  EXPECT_TRUE(r.out[600 + static_cast<int>(1.05 / kDt)].has_gyro);
}

TEST(SensorArrayMag, SlowMagnetometerWithRelativeOffsets) {
  // Magnetometers deliver every 5th cycle, sensor 2's misses half of them; residual hard-iron
  // differences of a few µT are learned, so the output does not step with the mask.
  Board b = thesis_board(4);
  b.mag_bias = vectors({Vec3(2.0, -1.0, 0.5), Vec3(-1.5, 0.0, 2.0), Vec3(3.0, 3.0, -3.0), Vec3(0.0, -2.0, 0.0)});
  Vec3 common;
  board_biases(b, b.mag_bias, Quantity::mag, &common);
  Rig rig(b, smooth_motion(0.5, 0.3), 31);
  ErrorStats st;
  int outputs = 0;
  for (int i = 0; i < 6000; ++i) {
    const BoardSample out = rig.step([](int c, Rig::Samples& s) {
      for (auto& x : s) x.has_mag = c % 5 == 0;
      if ((c / 5) % 2 == 1) s[2].has_mag = false;
    });
    EXPECT_EQ(out.has_mag, i % 5 == 0);
    if (!out.has_mag) continue;
    ++outputs;
    EXPECT_EQ(out.mag_sensor_mask, ((i / 5) % 2 == 1) ? 0xBu : 0xFu);
    if (i < 3000) continue;
    st.add(out.field_uT - rig.truth().field_uT - common, out.field_noise_var_uT2);
  }
  EXPECT_EQ(outputs, 1200);
  EXPECT_LT(st.mean().cwiseAbs().maxCoeff(), 0.1);
  EXPECT_NEAR(st.var() / st.reported_var(), 1.0, 0.1);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(rig.array().health(k).channel[2].state, SensorState::ok);
}

}  // namespace
}  // namespace imu::fusion
