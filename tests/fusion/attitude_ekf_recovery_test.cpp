// The attitude EKF's rest detector against slow turns, and its recovery from a tilt it is
// sure of and wrong about (AttitudeEkfParams::accel.max_rejection_time_s,
// fusion.accel_rejection.max_rejection_time_s).
//
// The failure it mends, found on the simulated board in slow, large motion
// (sim_accuracy_benchmark --quick combined:30:1:0.05:1 --duration 120, seed 102: 136° RMS): a
// turn slower than the rest detector's threshold is taken for rest, the zero-rate update
// teaches the filter the turn as gyro bias with a tiny variance, the tilt drifts, and every
// accelerometer sample is then refused by the innovation gate, for ever.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/support/random_draws.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kG;
const Vec3 kRecoveryFieldEnu_uT(0.0, 21.5, -44.0);

// A board at 100 Hz turning at `rate_board_radps` (constant within a phase) with an extra
// linear acceleration in the world frame, its gyro carrying a constant bias.
struct Board {
  Quat q_true = Quat::Identity();
  Vec3 gyro_bias_radps{0.01, -0.02, 0.015};
  double t_s = 0.0;
  std::mt19937 rng{11};
  std::normal_distribution<double> n01{0.0, 1.0};

  BoardSample step(const Vec3& rate_board_radps, const Vec3& lin_world_mps2, double dt = 0.01) {
    q_true = (q_true * test::quat_from_rotation_vector(rate_board_radps * dt)).normalized();
    t_s += dt;
    BoardSample s;
    s.t_s = t_s;
    s.gyro_radps = rate_board_radps + gyro_bias_radps + 0.0017 * test::draw_vec3(n01, rng);
    s.accel_mps2 = q_true.conjugate() * (Vec3(0, 0, kG) + lin_world_mps2) + 0.03 * test::draw_vec3(n01, rng);
    s.field_uT = q_true.conjugate() * kRecoveryFieldEnu_uT + 0.5 * test::draw_vec3(n01, rng);
    s.has_gyro = s.has_accel = s.has_mag = true;
    return s;
  }
};

double tilt_error_deg(const AttitudeEkf& ekf, const Board& board) {
  return rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, board.q_true).inclination_rad);
}

struct SlowTurnRun {
  double tilt_after_rest_deg = 0.0;
  double worst_tilt_deg = 0.0;
  double final_tilt_deg = 0.0;
  std::uint32_t recoveries = 0;
  std::uint32_t reset_counter = 0;
};

// 10 s still (the bias is learned), then `turn_s` of a steady 0.03 rad/s (1.7 °/s) turn about
// the board's x axis, below the rest detector's 2 °/s, then `after_s` turning about the
// vertical at `after_rate_radps` (z: the accelerometer keeps seeing only gravity).
SlowTurnRun run_slow_turn(const AttitudeEkfParams& params, double turn_s, double after_s,
                          double after_rate_radps = 0.0) {
  Board board;
  AttitudeEkf ekf(params);
  SlowTurnRun r;
  for (int i = 0; i < 1000; ++i) ekf.update(board.step(Vec3::Zero(), Vec3::Zero()));
  r.tilt_after_rest_deg = tilt_error_deg(ekf, board);
  const int turn_steps = static_cast<int>(turn_s * 100.0);
  const int steps = turn_steps + static_cast<int>(after_s * 100.0);
  for (int i = 0; i < steps; ++i) {
    const Vec3 after_rate = board.q_true.conjugate() * Vec3(0.0, 0.0, after_rate_radps);
    ekf.update(board.step(i < turn_steps ? Vec3(0.03, 0.0, 0.0) : after_rate, Vec3::Zero()));
    const double tilt = tilt_error_deg(ekf, board);
    r.worst_tilt_deg = std::max(r.worst_tilt_deg, tilt);
    r.final_tilt_deg = tilt;
  }
  r.recoveries = ekf.estimate().accel_recoveries;
  r.reset_counter = ekf.estimate().reset_counter;
  return r;
}

// The rest detector without its drift check: only the gyro rate and the accelerometer's jitter.
AttitudeEkfParams without_drift_check(AttitudeEkfParams p) {
  p.rest.accel_drift_mps2 = std::numeric_limits<double>::infinity();
  p.rest.field_drift_uT = std::numeric_limits<double>::infinity();
  return p;
}

// The rest detection as it was: no drift check, and every zero-rate update taken (no
// innovation gate).
AttitudeEkfParams without_drift_check_or_gate(AttitudeEkfParams p) {
  p = without_drift_check(p);
  p.rest.bias_gate_chi2 = std::numeric_limits<double>::infinity();
  return p;
}

TEST(AttitudeEkfRestDetection, TheZeroRateGateAloneKeepsASlowTurnOutOfTheBias) {
  // The detector without its drift check takes the 1.7 °/s turn for rest; the zero-rate
  // update's gate refuses readings that far from a learned bias, so the tilt stays.
  AttitudeEkfParams no_recovery;
  no_recovery.accel.max_rejection_time_s = 0.0;
  const SlowTurnRun r = run_slow_turn(without_drift_check(no_recovery), 90.0, 0.0);
  std::printf("90 s turn at 1.7 deg/s, zero-rate gate only: worst tilt %.3f deg (end %.3f)\n", r.worst_tilt_deg,
              r.final_tilt_deg);
  EXPECT_LT(r.worst_tilt_deg, 0.5);
}

TEST(AttitudeEkfRestDetection, DoesNotTakeATurnSlowerThanItsGyroThresholdForRest) {
  AttitudeEkfParams no_recovery;
  no_recovery.accel.max_rejection_time_s = 0.0;  // the detector alone
  const SlowTurnRun fooled = run_slow_turn(without_drift_check_or_gate(no_recovery), 90.0, 0.0);
  const SlowTurnRun steady = run_slow_turn(no_recovery, 90.0, 0.0);
  std::printf(
      "90 s turn at 1.7 deg/s: rest detector without the drift check worst tilt %.1f deg (end %.1f); with "
      "it %.3f deg (end %.3f)\n",
      fooled.worst_tilt_deg, fooled.final_tilt_deg, steady.worst_tilt_deg, steady.final_tilt_deg);
  EXPECT_LT(steady.tilt_after_rest_deg, 0.5);
  EXPECT_GT(fooled.final_tilt_deg, 10.0) << "the scenario must fool the old detector";
  EXPECT_LT(steady.worst_tilt_deg, 2.0);
}

// A filter made sure of a wrong tilt (here by the old detector during a 20 s turn) refuses
// gravity while the board keeps turning (0.2 rad/s about the vertical: never at rest again)
// and creeps back over minutes; the recovery relearns the tilt at once. Measured: 1.63° left
// after 60 s without, 0.069° with (one recovery).
TEST(AttitudeEkfRecovery, RelearnsATiltThatGravityHasContradictedForTheRecoveryTime) {
  AttitudeEkfParams no_recovery;
  no_recovery.accel.max_rejection_time_s = 0.0;
  const SlowTurnRun stuck = run_slow_turn(without_drift_check_or_gate(no_recovery), 20.0, 60.0, 0.2);
  const SlowTurnRun recovered = run_slow_turn(without_drift_check_or_gate(AttitudeEkfParams{}), 20.0, 60.0, 0.2);
  std::printf(
      "20 s slow turn taken for rest, then 60 s turning at 0.2 rad/s: without recovery worst %.1f, at the end %.1f "
      "deg; "
      "with it worst %.1f, at the end %.3f deg (%u recoveries, reset counter %u)\n",
      stuck.worst_tilt_deg, stuck.final_tilt_deg, recovered.worst_tilt_deg, recovered.final_tilt_deg,
      recovered.recoveries, recovered.reset_counter);
  EXPECT_GT(stuck.worst_tilt_deg, 10.0) << "the scenario must make the filter sure of a wrong tilt";
  EXPECT_GT(stuck.final_tilt_deg, 1.0);
  EXPECT_EQ(stuck.recoveries, 0u);
  EXPECT_GE(recovered.recoveries, 1u);
  EXPECT_GE(recovered.reset_counter, recovered.recoveries);  // consumers see the jump
  EXPECT_LT(recovered.final_tilt_deg, 0.25 * stuck.final_tilt_deg);
  EXPECT_LT(recovered.final_tilt_deg, 0.3);
}

// A manoeuvre shorter than the recovery time (5 s at 5 m/s², most samples refused) is
// waited out: the run is the same sample for sample as without the recovery.
TEST(AttitudeEkfRecovery, WaitsOutAManoeuvreShorterThanTheRecoveryTime) {
  auto run = [](const AttitudeEkfParams& params, int* refused) {
    Board board;
    AttitudeEkf ekf(params);
    for (int i = 0; i < 1000; ++i) ekf.update(board.step(Vec3::Zero(), Vec3::Zero()));
    for (int i = 0; i < 500; ++i) {
      ekf.update(board.step(Vec3::Zero(), Vec3(5.0, 0.0, 0.0)));
      *refused += ekf.estimate().accel_rejected ? 1 : 0;
    }
    for (int i = 0; i < 1000; ++i) ekf.update(board.step(Vec3::Zero(), Vec3::Zero()));
    return ekf.estimate();
  };
  int refused = 0, refused_without = 0;
  AttitudeEkfParams no_recovery;
  no_recovery.accel.max_rejection_time_s = 0.0;
  const AttitudeEstimate with = run(AttitudeEkfParams{}, &refused);
  const AttitudeEstimate without = run(no_recovery, &refused_without);
  std::printf("5 s at 5 m/s^2: %d of 500 samples refused\n", refused);
  EXPECT_GT(refused, 400) << "the manoeuvre must be refused for the test to mean anything";
  EXPECT_EQ(with.accel_recoveries, 0u);
  EXPECT_EQ(with.reset_counter, without.reset_counter);
  EXPECT_EQ(with.q_world_from_board.coeffs(), without.q_world_from_board.coeffs());
}

// Started during a jolt whose specific force has the norm of gravity but points 30° away from
// it: nothing in the first sample tells it from gravity, so the filter starts 30° off and
// takes the home field's dip through that tilt. Gravity then corrects the tilt; the field,
// seen through the corrected tilt, has another dip, and must still be taken for the home field:
// as a new field it would be fused against the heading the misled start left (130° off).
TEST(AttitudeEkfRecovery, AFilterStartedDuringAJoltFusesTheFieldOnceGravityCorrectsItsTilt) {
  Board board;
  AttitudeEkf ekf{AttitudeEkfParams{}};
  const Vec3 up(0.0, 0.0, kG);
  const Vec3 jolt_mps2 = Quat(Eigen::AngleAxisd(deg_to_rad(30.0), Vec3::UnitX())) * up - up;
  for (int i = 0; i < 50; ++i) ekf.update(board.step(Vec3::Zero(), jolt_mps2));
  const double tilt_at_start_deg = tilt_error_deg(ekf, board);
  int fused_in_last_10_s = 0;
  for (int i = 0; i < 6000; ++i) {
    ekf.update(board.step(Vec3::Zero(), Vec3::Zero()));
    if (i >= 5000 && !ekf.estimate().mag_unused) ++fused_in_last_10_s;
  }
  const AttitudeErrorRad e = attitude_error(ekf.estimate().q_world_from_board, board.q_true);
  std::printf(
      "started in a 30 deg jolt: tilt %.1f deg after it; after 60 s still: tilt %.2f, heading %.2f deg, "
      "field fused in %d of the last 1000 samples\n",
      tilt_at_start_deg, rad_to_deg(e.inclination_rad), rad_to_deg(e.heading_rad), fused_in_last_10_s);
  EXPECT_GT(tilt_at_start_deg, 20.0) << "the jolt must mislead the start";
  EXPECT_LT(rad_to_deg(e.inclination_rad), 0.5);
  EXPECT_LT(std::abs(rad_to_deg(e.heading_rad)), 2.0);
  EXPECT_GT(fused_in_last_10_s, 900);
}

}  // namespace
}  // namespace imu::fusion
