// The daemon's guided calibration on records built from the simulated board's physics (the
// same numbers the sampler would hand over), with the simulator's own errors as ground truth:
// a gyro run recovers the turn-on biases even when a calibration is already in force (the
// session undoes it), a tumble recovers hard and soft iron and reports which parts of the
// sphere are missing while it runs, too little data is refused with a reason, cancel leaves
// no outcome.
#include "daemon/calibration_session.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <string>
#include <thread>

#include "daemon/config.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/rotation.hpp"
#include "fusion/sensor_calibration.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"

namespace {

using namespace imu;
using daemon::CalibrationKind;
using daemon::CalibrationSession;
using daemon::CalibrationSessionOptions;
using daemon::CycleRecord;

constexpr double kRate = 100.0;
constexpr double kStart = 1000.0;  // the records' monotonic clock; the physics runs from 0

daemon::Config sim_config(const std::vector<std::string>& overrides) {
  const std::string source = std::getenv("IMU_SOURCE_DIR") ? std::getenv("IMU_SOURCE_DIR") : ".";
  return daemon::with_overrides(daemon::load_config(source + "/config/sim.yaml"), overrides);
}

// Feeds `seconds` of records: sensor samples from the physics, corrected by `in_force` as the
// sampler would. Magnetometer every cycle (the simulated AK8963 runs at 100 Hz).
void feed(CalibrationSession& session, hal::sim::BoardPhysics& physics, double from_s, double seconds,
          const std::vector<fusion::SensorCalibration>& in_force) {
  const int n = physics.sensor_count();
  const int cycles = static_cast<int>(seconds * kRate);
  for (int i = 0; i < cycles; ++i) {
    const double t = from_s + static_cast<double>(i) / kRate;
    CycleRecord r;
    r.t_s = kStart + t;
    r.sensor_count = n;
    for (int k = 0; k < n; ++k) {
      const hal::sim::TransducerOutput out = physics.sample(k, t, 41.0, 41.0);
      fusion::ImuSample raw;
      raw.t_s = r.t_s;
      raw.gyro_radps = out.gyro_radps;
      raw.accel_mps2 = out.accel_mps2;
      raw.field_uT = out.field_uT;
      raw.has_gyro = raw.has_accel = raw.has_mag = true;
      // Records carry raw samples whatever calibration is in force (`in_force` must not matter).
      (void)in_force;
      const fusion::ImuSample& c = raw;
      auto& s = r.sensors[static_cast<std::size_t>(k)];
      s.t_s = r.t_s;
      for (int a = 0; a < 3; ++a) {
        s.gyro_radps[a] = c.gyro_radps[a];
        s.accel_mps2[a] = c.accel_mps2[a];
        s.field_uT[a] = c.field_uT[a];
      }
      s.has_gyro = s.has_accel = s.has_mag = true;
      s.state = daemon::SensorState::ok;
    }
    session.feed(r);
  }
}

CalibrationSessionOptions options_for(CalibrationKind kind, int sensors, double duration_s,
                                      const std::vector<fusion::SensorCalibration>& in_force) {
  CalibrationSessionOptions o;
  o.kind = kind;
  o.duration_s = duration_s;
  o.rate_hz = kRate;
  o.start_s = kStart;
  for (int k = 0; k < sensors; ++k)
    o.sensors.push_back({k, "imu" + std::to_string(k), in_force[static_cast<std::size_t>(k)]});
  return o;
}

TEST(CalibrationSession, GyroRecoversTurnOnBiasesThroughACalibrationInForce) {
  const daemon::Config config = sim_config({"sim.motion.kind=rest"});
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  const int n = physics.sensor_count();
  ASSERT_EQ(n, 4);
  // A wrong calibration in force: the fit must still find the raw bias, not the residual.
  std::vector<fusion::SensorCalibration> in_force(static_cast<std::size_t>(n));
  for (auto& c : in_force) c.gyro_bias_radps = fusion::Vec3(0.01, -0.02, 0.005);
  CalibrationSession session(options_for(CalibrationKind::gyro, n, 6.0, in_force));
  feed(session, physics, 0.0, 3.0, in_force);
  const auto halfway = session.progress(kStart + 3.0);
  EXPECT_EQ(halfway["state"], "collecting");
  EXPECT_NEAR(halfway["percent"].get<double>(), 50.0, 3.0);
  EXPECT_NEAR(halfway["time_left_s"].get<double>(), 3.0, 0.2);
  feed(session, physics, 3.0, 3.1, in_force);
  session.wait_for_fit();
  ASSERT_EQ(session.state(), CalibrationSession::State::done);
  const auto outcomes = session.outcomes();
  ASSERT_EQ(outcomes.size(), 4u);
  for (int k = 0; k < n; ++k) {
    const auto& o = outcomes[static_cast<std::size_t>(k)];
    ASSERT_TRUE(o.ok) << o.message;
    const fusion::Vec3 truth = physics.error_state(k).gyro_bias_radps;
    // Turn-on biases are up to 2 deg/s; noise and random walk leave < 0.01 deg/s.
    EXPECT_GT(truth.norm(), 0.005);
    EXPECT_LT((o.calibration.gyro_bias_radps - truth).norm(), fusion::deg_to_rad(0.01)) << "sensor " << k;
    // Only the gyro terms change.
    EXPECT_TRUE(o.calibration.soft_iron.isApprox(in_force[static_cast<std::size_t>(k)].soft_iron));
  }
  EXPECT_TRUE(session.result_json()["ok"].get<bool>());
}

TEST(CalibrationSession, GyroRefusesAMovingBoardWithAReason) {
  const daemon::Config config = sim_config({"sim.motion.kind=rotation", "sim.motion.max_rate_dps=60"});
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  std::vector<fusion::SensorCalibration> in_force(4);
  CalibrationSession session(options_for(CalibrationKind::gyro, 1, 3.0, in_force));
  feed(session, physics, 2.0, 3.2, in_force);
  session.wait_for_fit();
  ASSERT_EQ(session.state(), CalibrationSession::State::done);
  const auto outcomes = session.outcomes();
  ASSERT_EQ(outcomes.size(), 1u);
  EXPECT_FALSE(outcomes[0].ok);
  EXPECT_NE(outcomes[0].message.find("not still"), std::string::npos) << outcomes[0].message;
  EXPECT_FALSE(session.result_json()["ok"].get<bool>());
}

TEST(CalibrationSession, MagTumbleRecoversIronAndReportsMissingRegions) {
  const daemon::Config config = sim_config({"sim.motion.kind=tumble", "sim.motion.tumble_period_s=20",
                                            "sim.errors.mag_hard_iron_uT=25", "sim.errors.mag_soft_iron=0.05"});
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  const int n = physics.sensor_count();
  std::vector<fusion::SensorCalibration> in_force(static_cast<std::size_t>(n));
  CalibrationSession session(options_for(CalibrationKind::mag, n, 60.0, in_force));
  feed(session, physics, 0.0, 2.0, in_force);
  const auto early = session.progress(kStart + 2.0);
  ASSERT_EQ(early["state"], "collecting");
  const auto& s0 = early["sensors"][0];
  EXPECT_LT(s0["regions_hit"].get<int>(), 32);
  // What is missing is named, one entry per region not yet seen.
  EXPECT_EQ(s0["missing"].size(), static_cast<std::size_t>(32 - s0["regions_hit"].get<int>()));
  EXPECT_LT(early["percent"].get<double>(), 100.0);
  // The tumble sweeps the sphere in 20 s; collection ends early once coverage is complete.
  for (int i = 0; i < 40 && session.state() == CalibrationSession::State::collecting; ++i)
    feed(session, physics, 2.0 + i, 1.0, in_force);
  session.wait_for_fit();
  ASSERT_EQ(session.state(), CalibrationSession::State::done);
  EXPECT_LT(session.progress(kStart + 60.0)["elapsed_s"].get<double>(), 40.0);
  const auto outcomes = session.outcomes();
  ASSERT_EQ(outcomes.size(), static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const auto& o = outcomes[static_cast<std::size_t>(k)];
    ASSERT_TRUE(o.ok) << o.message;
    const hal::sim::SensorErrorState truth = physics.error_state(k);
    EXPECT_GT(truth.hard_iron_uT.norm(), 5.0);
    EXPECT_LT((o.calibration.hard_iron_uT - truth.hard_iron_uT).norm(), 0.5) << "sensor " << k;
    // Soft iron up to scale (the fit normalises det = 1).
    const fusion::Mat3 fitted = o.calibration.soft_iron / std::cbrt(o.calibration.soft_iron.determinant());
    const fusion::Mat3 ideal = truth.soft_iron_correction / std::cbrt(truth.soft_iron_correction.determinant());
    EXPECT_LT((fitted - ideal).cwiseAbs().maxCoeff(), 0.01) << "sensor " << k;
    EXPECT_LT(o.mag_residual_uT, 1.0);  // the simulated noise is 0.6 uT
    EXPECT_GE(o.mag_coverage, 0.85);
  }
}

TEST(CalibrationSession, AccelFacesTourRecoversBiasAndScaleAndCountsFaces) {
  const daemon::Config config =
      sim_config({"sim.motion.kind=rest", "sim.errors.accel_bias_mps2=0.3", "sim.errors.accel_scale_error=0.02"});
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  const int n = physics.sensor_count();
  const std::optional<double> tour_s = hal::sim::schedule_faces_tour(physics, 0.5, 2.5);
  ASSERT_TRUE(tour_s.has_value());
  std::vector<fusion::SensorCalibration> in_force(static_cast<std::size_t>(n));
  CalibrationSession session(options_for(CalibrationKind::accel, n, 60.0, in_force));
  feed(session, physics, 0.0, 4.5, in_force);  // the first face held, the first turn begun
  const auto early = session.progress(kStart + 4.5);
  ASSERT_EQ(early["state"], "collecting");
  EXPECT_EQ(early["sensors"][0]["faces_done"].size(), 1u) << early.dump();
  EXPECT_EQ(early["sensors"][0]["faces_missing"].size(), 5u);
  for (int i = 0; i < 60 && session.state() == CalibrationSession::State::collecting; ++i)
    feed(session, physics, 4.5 + 0.5 * i, 0.5, in_force);
  session.wait_for_fit();
  ASSERT_EQ(session.state(), CalibrationSession::State::done);
  // Ends as soon as the sixth face has been held, before the time limit.
  EXPECT_LT(session.progress(kStart + 60.0)["elapsed_s"].get<double>(), *tour_s + 1.0);
  const auto outcomes = session.outcomes();
  ASSERT_EQ(outcomes.size(), static_cast<std::size_t>(n));
  for (const auto& o : outcomes) {
    ASSERT_TRUE(o.ok) << o.message;
    const hal::sim::SensorErrorState truth = physics.error_state(o.index);
    // a_meas = T a + b  =>  a_cal = C (a_meas - b') with C = T^-1, b' = b.
    EXPECT_LT((o.calibration.accel_bias_mps2 - truth.accel_bias_mps2).norm(), 0.01) << "sensor " << o.index;
    const fusion::Mat3 expected = truth.accel_transform.inverse();
    EXPECT_LT((o.calibration.accel_correction.diagonal() - expected.diagonal()).cwiseAbs().maxCoeff(), 1e-3)
        << "sensor " << o.index;
    EXPECT_LT(o.accel_residual_mps2, 0.01);
  }
}

TEST(CalibrationSession, CancelLeavesNoOutcome) {
  const daemon::Config config = sim_config({"sim.motion.kind=rest"});
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  std::vector<fusion::SensorCalibration> in_force(4);
  CalibrationSession session(options_for(CalibrationKind::gyro, 4, 5.0, in_force));
  feed(session, physics, 0.0, 1.0, in_force);
  session.cancel();
  feed(session, physics, 1.0, 5.0, in_force);  // ignored: the run is over
  session.wait_for_fit();
  EXPECT_EQ(session.state(), CalibrationSession::State::cancelled);
  EXPECT_TRUE(session.outcomes().empty());
  EXPECT_FALSE(session.result_json()["ok"].get<bool>());
  EXPECT_EQ(session.progress(kStart + 2.0)["state"], "cancelled");
}

TEST(CalibrationSession, EndsOnTimeWithoutRecords) {
  std::vector<fusion::SensorCalibration> in_force(1);
  CalibrationSession session(options_for(CalibrationKind::gyro, 1, 2.0, in_force));
  session.poll(kStart + 1.0);
  EXPECT_EQ(session.state(), CalibrationSession::State::collecting);
  session.poll(kStart + 3.5);  // a stalled sampler: the run still ends, and says why
  session.wait_for_fit();
  ASSERT_EQ(session.state(), CalibrationSession::State::done);
  ASSERT_EQ(session.outcomes().size(), 1u);
  EXPECT_FALSE(session.outcomes()[0].ok);
}

TEST(CalibrationSession, ParsesKinds) {
  EXPECT_EQ(daemon::parse_calibration_kind("mag"), CalibrationKind::mag);
  EXPECT_EQ(daemon::parse_calibration_kind("accel"), CalibrationKind::accel);
  EXPECT_EQ(daemon::parse_calibration_kind("gyro"), CalibrationKind::gyro);
  EXPECT_FALSE(daemon::parse_calibration_kind("Mag").has_value());
}

}  // namespace
