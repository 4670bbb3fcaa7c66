// Synthetic boards for the attitude filter's motion tests (attitude_ekf_motion_test.cpp,
// motion_switching_ekf_test.cpp): a swaying, turning board at 100 Hz and a level board that
// drives off.
#pragma once

#include <cmath>
#include <random>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/support/random_draws.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {

inline const Vec3 kMotionFieldEnu_uT(0.0, 21.5, -44.0);  // 49 µT, dip 64°
inline constexpr double kTwoPi = 6.283185307179586;

using test::quat_from_rotation_vector;

// A swaying, turning board at 100 Hz: rate (board axes) and linear acceleration (world)
// are sums of slow tones, so velocity and position stay bounded as on a real body.
struct SwayingBoard {
  double rate_amp_radps = 1.0;
  double sway_amp_mps2 = 2.0;
  double field_wobble = 0.0;           // relative norm fluctuation of the field (a magnet nearby)
  Quat field_turn = Quat::Identity();  // the world field turned by this (iron nearby)
  Vec3 gyro_bias_radps{0.03, -0.025, 0.02};
  Quat q_true = Quat::Identity();
  double t_s = 0.0;
  std::mt19937 rng{7};
  std::normal_distribution<double> n01{0.0, 1.0};

  Vec3 noise(double sigma) { return sigma * imu::test::draw_vec3(n01, rng); }
  Vec3 rate(double t) const {
    return rate_amp_radps *
           Vec3(std::sin(kTwoPi * 0.21 * t), std::sin(kTwoPi * 0.13 * t + 1.0), std::sin(kTwoPi * 0.31 * t + 2.0));
  }
  Vec3 lin_world(double t) const {
    return sway_amp_mps2 *
           Vec3(std::sin(kTwoPi * 0.15 * t), std::cos(kTwoPi * 0.25 * t), 0.3 * std::sin(kTwoPi * 0.2 * t));
  }
  BoardSample step(double dt) {
    const Vec3 w = rate(t_s + 0.5 * dt);
    q_true = (q_true * quat_from_rotation_vector(w * dt)).normalized();
    t_s += dt;
    BoardSample s;
    s.t_s = t_s;
    s.gyro_radps = w + gyro_bias_radps + noise(0.0017);
    s.accel_mps2 = q_true.conjugate() * (Vec3(0, 0, test::kG) + lin_world(t_s)) + noise(0.03);
    const double wobble = 1.0 + field_wobble * std::sin(kTwoPi * 0.7 * t_s);
    s.field_uT = q_true.conjugate() * (field_turn * (wobble * kMotionFieldEnu_uT)) + noise(0.5);
    s.has_gyro = s.has_accel = s.has_mag = true;
    return s;
  }
};

// The level board of the drive-off: 10 s still, 20 s at 2 m/s² along x, then the cruise.
struct DriveOffBoard {
  SwayingBoard board;
  DriveOffBoard() {
    board.rate_amp_radps = 0.0;
    board.sway_amp_mps2 = 0.0;
    board.gyro_bias_radps.setZero();
  }
  double start_s = 10.0;  // 20 s at 2 m/s² from here, then a cruise
  bool accelerating() const { return board.t_s > start_s && board.t_s <= start_s + 20.0; }
  BoardSample step() {
    BoardSample s = board.step(0.01);
    if (accelerating()) s.accel_mps2 += board.q_true.conjugate() * Vec3(2.0, 0.0, 0.0);
    return s;
  }
  double tilt_deg(const Quat& q) const { return rad_to_deg(attitude_error(q, board.q_true).inclination_rad); }
};

}  // namespace imu::fusion
