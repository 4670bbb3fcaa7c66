// Lever arms and the angular acceleration: the accelerometers moved to the board origin, the
// backward derivative of the gyro, and the joint least squares, against exact kinematics.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <random>

#include "fusion/lever_arm.hpp"
#include "fusion/sensor_array.hpp"
#include "tests/fusion/sensor_array_rig.hpp"

namespace imu::fusion {
namespace {

using namespace test_rig;

// ---- Lever arms ------------------------------------------------------------------------------

const AngularAccelMethod kMethods[] = {AngularAccelMethod::gyro_derivative, AngularAccelMethod::accel_least_squares,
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
      naive += b.params.geometry[static_cast<std::size_t>(k)].R_board_from_sensor *
               rig.samples()[static_cast<std::size_t>(k)].accel_mps2 / 4.0;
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

double run_accel_rms(AngularAccelMethod m, double lowpass_hz, const MotionFn& motion, int cycles, double* reported_var,
                     double* empirical_var) {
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
    std::printf("  %-34s rms error slow %.5f  brisk %.5f m/s^2   (sigma/sqrt(4) = %.5f)\n", f.name, f.rms_rest,
                f.rms_brisk, plain);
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

}  // namespace
}  // namespace imu::fusion
