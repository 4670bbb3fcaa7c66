// The simulated board's physics: what each sensor reads at rest and in motion (frames, lever
// arms), the error model's statistics against its parameters, determinism from the seed, the
// truth accessors, and faults confined to their windows.
#include "hal/sim/board_physics.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <vector>

#include "fusion/rotation.hpp"
#include "tests/support/sensor_constants.hpp"

// Counts heap allocations, to prove sample() makes none. GCC warns (wrongly) about free() on
// memory from operator new once it inlines these replacements into std::allocator.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
std::atomic<long> g_allocations{0};
}
void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace imu::hal::sim {
namespace {

using fusion::Mat3;
using fusion::Quat;
using fusion::Vec3;

constexpr double kDeg = fusion::kPi / 180.0;
using ::imu::test::kG;

SensorPlacement placed(const char* name, Vec3 position_m, double yaw_deg, double pitch_deg, double roll_deg) {
  return {name, position_m, fusion::rotation_from_yaw_pitch_roll(yaw_deg * kDeg, pitch_deg * kDeg, roll_deg * kDeg)};
}

// No errors at all: the outputs are the physics alone.
SimulationParams ideal_params() {
  SimulationParams p;
  p.errors.gyro_noise_density_dps_rthz = 0.0;
  p.errors.gyro_turn_on_bias_dps = 0.0;
  p.errors.gyro_bias_random_walk_dps_rts = 0.0;
  p.errors.accel_noise_density_ug_rthz = 0.0;
  p.errors.mag_noise_uT = 0.0;
  p.sensors = {placed("origin", Vec3::Zero(), 0, 0, 0), placed("lever", Vec3(0.0254, 0.03556, 0.0), 0, 0, 0),
               placed("upside_down", Vec3::Zero(), 0, 0, 180), placed("yawed", Vec3(0.0254, 0.0, 0.0), 90, 0, 0)};
  return p;
}

void expect_vec_near(const Vec3& actual, const Vec3& expected, double tol) {
  EXPECT_NEAR((actual - expected).norm(), 0.0, tol)
      << "actual " << actual.transpose() << " expected " << expected.transpose();
}

TEST(BoardPhysics, AtRestEachSensorReadsGravityUpAndTheFieldInItsOwnAxes) {
  BoardPhysics board(ideal_params());
  const Vec3 field(0.0, 21.5, -44.0);
  // Hand-worked: roll 180 flips y and z; yaw +90 maps board y onto sensor x.
  const TransducerOutput o0 = board.sample(0, 1.0, 41.0, 41.0);
  expect_vec_near(o0.accel_mps2, Vec3(0, 0, kG), 1e-12);
  expect_vec_near(o0.gyro_radps, Vec3::Zero(), 1e-15);
  expect_vec_near(o0.field_uT, field, 1e-12);
  const TransducerOutput o1 = board.sample(1, 1.0, 41.0, 41.0);  // a lever arm changes nothing at rest
  expect_vec_near(o1.accel_mps2, Vec3(0, 0, kG), 1e-12);
  expect_vec_near(o1.field_uT, field, 1e-12);
  const TransducerOutput o2 = board.sample(2, 1.0, 41.0, 41.0);
  expect_vec_near(o2.accel_mps2, Vec3(0, 0, -kG), 1e-12);
  expect_vec_near(o2.field_uT, Vec3(0.0, -21.5, 44.0), 1e-12);
  const TransducerOutput o3 = board.sample(3, 1.0, 41.0, 41.0);
  expect_vec_near(o3.accel_mps2, Vec3(0, 0, kG), 1e-12);
  expect_vec_near(o3.field_uT, Vec3(21.5, 0.0, -44.0), 1e-12);
  EXPECT_DOUBLE_EQ(o0.temperature_degC, 25.0);

  // The board rolled +90 deg about x: its y axis points up, its z axis south.
  SimulationParams rolled = ideal_params();
  rolled.motion.initial_ypr_deg = {0.0, 0.0, 90.0};
  BoardPhysics board2(rolled);
  expect_vec_near(board2.sample(0, 0.5, 41, 41).accel_mps2, Vec3(0, kG, 0), 1e-12);
  expect_vec_near(board2.sample(0, 0.5, 41, 41).field_uT, Vec3(0.0, -44.0, -21.5), 1e-12);
  const BoardTruth truth = board2.truth(0.5);
  expect_vec_near(truth.specific_force_board_mps2, Vec3(0, kG, 0), 1e-12);
  expect_vec_near(truth.field_board_uT, Vec3(0.0, -44.0, -21.5), 1e-12);
}

TEST(BoardPhysics, ConstantRotationAddsExactlyTheCentripetalTerm) {
  SimulationParams p = ideal_params();
  p.motion.kind = MotionKind::spin;
  p.motion.max_rate_dps = 360.0;  // 2π rad/s about board z
  BoardPhysics board(p);
  const double w = 2.0 * fusion::kPi;
  for (double t : {1.5, 2.0, 7.25}) {  // after the 1 s spin-up
    const BoardTruth truth = board.truth(t);
    expect_vec_near(truth.angular_velocity_board_radps, Vec3(0, 0, w), 1e-12);
    const TransducerOutput origin = board.sample(0, t, 41, 41);
    const TransducerOutput lever = board.sample(1, t, 41, 41);
    // Same axes, so the difference is the lever-arm term alone, ω×(ω×r) = −ω² r here.
    const Vec3 r(0.0254, 0.03556, 0.0);
    expect_vec_near(lever.accel_mps2 - origin.accel_mps2, Vec3(-w * w * r.x(), -w * w * r.y(), 0), 1e-12);
    expect_vec_near(origin.accel_mps2, Vec3(0, 0, kG), 1e-12);
    expect_vec_near(lever.gyro_radps, Vec3(0, 0, w), 1e-12);
    // The yawed sensor at (0.0254, 0, 0): −ω² r points along board −x, which is its +y axis.
    const TransducerOutput yawed = board.sample(3, t, 41, 41);
    expect_vec_near(yawed.accel_mps2, Vec3(0.0, w * w * 0.0254, kG), 1e-12);
    expect_vec_near(yawed.gyro_radps, Vec3(0, 0, w), 1e-12);
  }
}

TEST(BoardPhysics, LeverArmTermsFollowTheTruthInArbitraryMotion) {
  SimulationParams p = ideal_params();
  p.motion = *motion_preset("fast");
  BoardPhysics board(p);
  for (int i = 0; i < 200; ++i) {
    const double t = 1.0 + 0.0731 * i;
    const BoardTruth truth = board.truth(t);
    const Vec3& w = truth.angular_velocity_board_radps;
    const Vec3& wd = truth.angular_acceleration_board_radps2;
    for (int k = 0; k < board.sensor_count(); ++k) {
      const SensorPlacement& s = board.placement(k);
      const Vec3 r = s.position_m;
      const Mat3 R_sb = s.R_board_from_sensor.transpose();
      const TransducerOutput out = board.sample(k, t, 41, 41);
      expect_vec_near(out.accel_mps2, R_sb * (truth.specific_force_board_mps2 + wd.cross(r) + w.cross(w.cross(r))),
                      1e-9);
      expect_vec_near(out.gyro_radps, R_sb * w, 1e-12);
      expect_vec_near(out.field_uT, R_sb * truth.field_board_uT, 1e-9);
      const TransducerOutput ideal = board.sensor_truth(k, t);
      expect_vec_near(ideal.accel_mps2, out.accel_mps2, 1e-12);
    }
  }
}

struct Stats {
  Vec3 mean = Vec3::Zero();
  Vec3 stddev = Vec3::Zero();
};
Stats stats_of(const std::vector<Vec3>& xs) {
  Stats s;
  for (const Vec3& x : xs) s.mean += x;
  s.mean /= static_cast<double>(xs.size());
  for (const Vec3& x : xs) s.stddev += (x - s.mean).cwiseAbs2();
  s.stddev = (s.stddev / static_cast<double>(xs.size() - 1)).cwiseSqrt();
  return s;
}

TEST(BoardPhysics, WhiteNoiseHasTheDensityTimesRootBandwidth) {
  SimulationParams p;
  p.seed = 42;
  p.errors.gyro_bias_random_walk_dps_rts = 0.0;  // only white noise on a constant bias
  p.sensors = ideal_params().sensors;
  BoardPhysics board(p);
  const int n = 20000;
  double t = 0.0;
  for (double bw : {20.0, 184.0}) {
    SCOPED_TRACE(testing::Message() << "bandwidth " << bw);
    std::vector<Vec3> gyro, accel, field, gyro_other;
    for (int i = 0; i < n; ++i) {
      t += (i % 3 == 0) ? 0.0007 : 0.0011;  // irregular sampling changes nothing
      gyro.push_back(board.sample(0, t, bw, bw).gyro_radps);
      accel.push_back(board.sample(1, t, bw, bw).accel_mps2);
      field.push_back(board.sample(2, t, bw, bw).field_uT);
      gyro_other.push_back(board.sample(3, t, bw, bw).gyro_radps);
    }
    const double gyro_sigma = 0.01 * kDeg * std::sqrt(bw);
    const double accel_sigma = 300e-6 * kG * std::sqrt(bw);
    const Stats g = stats_of(gyro), a = stats_of(accel), m = stats_of(field), g3 = stats_of(gyro_other);
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_NEAR(g.stddev[axis] / gyro_sigma, 1.0, 0.03);  // ~6 standard errors at n = 20000
      EXPECT_NEAR(a.stddev[axis] / accel_sigma, 1.0, 0.03);
      EXPECT_NEAR(m.stddev[axis] / 0.6, 1.0, 0.03);
    }
    // Independent sensors: their noises do not correlate.
    double cross = 0.0;
    for (int i = 0; i < n; ++i) cross += (gyro[i].x() - g.mean.x()) * (gyro_other[i].x() - g3.mean.x());
    EXPECT_LT(std::abs(cross / n / (g.stddev.x() * g3.stddev.x())), 0.04);
    // The means are the turn-on biases the truth accessor reports.
    expect_vec_near(g.mean, board.error_state(0).gyro_bias_radps, 5.0 * gyro_sigma / std::sqrt(n));
  }
}

TEST(BoardPhysics, TurnOnBiasesAreBoundedDifferentPerSensorAndSeedAndRepeatable) {
  std::vector<Vec3> seen;
  for (std::uint64_t seed : {1ULL, 2ULL, 3ULL, 99ULL}) {
    SimulationParams p;
    p.seed = seed;
    BoardPhysics a(p), b(p);  // the thesis board
    ASSERT_EQ(a.sensor_count(), 4);
    for (int k = 0; k < 4; ++k) {
      const Vec3 bias = a.error_state(k).gyro_turn_on_bias_radps;
      EXPECT_LE(bias.cwiseAbs().maxCoeff(), 5.0 * kDeg);
      EXPECT_EQ(bias, b.error_state(k).gyro_turn_on_bias_radps);
      for (const Vec3& other : seen) EXPECT_GT((bias - other).norm(), 1e-6);
      seen.push_back(bias);
    }
    // Identical seeds give identical output streams.
    for (int i = 0; i < 100; ++i) {
      const double t = 0.01 * i;
      EXPECT_EQ(a.sample(i % 4, t, 41, 41).gyro_radps, b.sample(i % 4, t, 41, 41).gyro_radps);
    }
  }
  // Across 16 sensors the biases spread over most of the +-5 dps range.
  double lo = 0.0, hi = 0.0;
  for (const Vec3& b : seen) {
    lo = std::min(lo, b.minCoeff());
    hi = std::max(hi, b.maxCoeff());
  }
  EXPECT_LT(lo, -3.0 * kDeg);
  EXPECT_GT(hi, 3.0 * kDeg);
}

TEST(BoardPhysics, BiasRandomWalkGrowsWithElapsedTimeHoweverItIsSampled) {
  // Variance after T seconds must be σ_rw² T whether reached in one call or in many.
  const double sigma_rw = 0.0005 * kDeg;  // rad/s/sqrt(s)
  const double horizon_s = 100.0;
  std::vector<double> one_step, many_steps;
  for (std::uint64_t seed = 1; seed <= 60; ++seed) {
    SimulationParams p;
    p.seed = seed;
    p.errors.gyro_turn_on_bias_dps = 0.0;
    p.errors.gyro_noise_density_dps_rthz = 0.0;
    BoardPhysics a(p), b(p);
    for (int k = 0; k < 4; ++k) {
      a.sample(k, horizon_s, 41, 41);
      for (int i = 1; i <= 200; ++i) b.sample(k, horizon_s * i / 200.0, 41, 41);
      for (int axis = 0; axis < 3; ++axis) {
        one_step.push_back(a.error_state(k).gyro_bias_radps[axis]);
        many_steps.push_back(b.error_state(k).gyro_bias_radps[axis]);
      }
      EXPECT_DOUBLE_EQ(a.error_state(k).last_sample_s, horizon_s);
    }
  }
  auto rms = [](const std::vector<double>& v) {
    double s = 0.0;
    for (double x : v) s += x * x;
    return std::sqrt(s / static_cast<double>(v.size()));
  };
  const double expected = sigma_rw * std::sqrt(horizon_s);
  // 720 values each: the rms is within ~8 % (3 standard errors).
  EXPECT_NEAR(rms(one_step) / expected, 1.0, 0.08);
  EXPECT_NEAR(rms(many_steps) / expected, 1.0, 0.08);
}

TEST(BoardPhysics, ScaleMisalignmentAndIronFollowTheReportedErrorState) {
  SimulationParams p = ideal_params();
  p.errors = mpu9250_datasheet_errors();
  p.errors.gyro_noise_density_dps_rthz = 0.0;
  p.errors.accel_noise_density_ug_rthz = 0.0;
  p.errors.mag_noise_uT = 0.0;
  p.errors.gyro_bias_random_walk_dps_rts = 0.0;
  p.motion = *motion_preset("moderate");
  p.seed = 5;
  BoardPhysics board(p);
  for (int k = 0; k < board.sensor_count(); ++k) {
    const SensorErrorState e = board.error_state(k);
    EXPECT_LE((e.gyro_transform - Mat3::Identity()).diagonal().cwiseAbs().maxCoeff(), 0.03);
    EXPECT_GT((e.gyro_transform - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-4);
    EXPECT_LE(e.accel_bias_mps2.cwiseAbs().maxCoeff(), 0.6);
    EXPECT_LE(e.hard_iron_uT.cwiseAbs().maxCoeff(), 30.0);
    EXPECT_GT(e.hard_iron_uT.norm(), 1.0);
    EXPECT_EQ(e.soft_iron_distortion, e.soft_iron_distortion.transpose());
    for (int i = 0; i < 50; ++i) {
      const double t = 2.0 + 0.37 * i;
      const TransducerOutput ideal = board.sensor_truth(k, t);
      const TransducerOutput out = board.sample(k, t, 41, 41);
      expect_vec_near(out.gyro_radps, e.gyro_transform * ideal.gyro_radps + e.gyro_bias_radps, 1e-12);
      expect_vec_near(out.accel_mps2, e.accel_transform * ideal.accel_mps2 + e.accel_bias_mps2, 1e-12);
      // The contract's calibration form recovers the true field exactly.
      expect_vec_near(e.soft_iron_correction * (out.field_uT - e.hard_iron_uT), ideal.field_uT, 1e-9);
    }
  }
}

TEST(BoardPhysics, FaultsAppearOnlyInsideTheirWindows) {
  SimulationParams clean = ideal_params();
  clean.errors.gyro_noise_density_dps_rthz = 0.01;  // noise on: windows must not shift it
  clean.errors.accel_noise_density_ug_rthz = 300.0;
  clean.errors.mag_noise_uT = 0.6;
  clean.errors.mag_soft_iron = 0.0;
  SimulationParams faulty = clean;
  FaultSpec spikes;
  spikes.sensor = 0;
  spikes.kind = FaultKind::spikes;
  spikes.start_s = 1.0;
  spikes.end_s = 2.0;
  spikes.magnitude = 7.0;
  spikes.probability = 0.05;
  FaultSpec step;
  step.sensor = 1;
  step.kind = FaultKind::bias_step;
  step.start_s = 3.0;
  step.end_s = 4.0;
  step.magnitude = 0.2;
  step.direction = Vec3(0.0, 0.0, 2.0);
  FaultSpec saturate;
  saturate.sensor = 2;
  saturate.kind = FaultKind::saturation;
  saturate.start_s = 5.0;
  saturate.end_s = 5.5;
  FaultSpec magnet;
  magnet.sensor = -1;
  magnet.kind = FaultKind::mag_disturbance;
  magnet.start_s = 6.0;
  magnet.end_s = 7.0;
  magnet.magnitude = 15.0;
  magnet.direction = Vec3(1.0, 0.0, 0.0);  // east, uniform
  FaultSpec register_level;                // the register models' business: no signal change
  register_level.sensor = 3;
  register_level.kind = FaultKind::disconnect;
  register_level.start_s = 0.0;
  faulty.faults = {spikes, step, saturate, magnet, register_level};

  BoardPhysics a(clean), b(faulty);
  int spike_count = 0;
  for (int i = 0; i < 8000; ++i) {  // 8 s at 1 kHz
    const double t = 0.001 * i;
    for (int k = 0; k < 4; ++k) {
      const TransducerOutput x = a.sample(k, t, 41, 41);
      const TransducerOutput y = b.sample(k, t, 41, 41);
      const Vec3 dg = y.gyro_radps - x.gyro_radps;
      const Vec3 da = y.accel_mps2 - x.accel_mps2;
      const Vec3 dm = y.field_uT - x.field_uT;
      const bool in_spikes = k == 0 && t >= 1.0 && t < 2.0;
      const bool in_step = k == 1 && t >= 3.0 && t < 4.0;
      const bool in_saturation = k == 2 && t >= 5.0 && t < 5.5;
      const bool in_magnet = t >= 6.0 && t < 7.0;
      if (in_spikes) {
        if (dg.norm() > 0.0) {
          ++spike_count;
          EXPECT_NEAR(dg.norm(), 7.0, 1e-9);
          EXPECT_NEAR(da.norm(), 50.0, 1e-9);  // the default accel spike
        }
      } else if (in_step) {
        expect_vec_near(dg, Vec3(0, 0, 0.2), 1e-12);
        expect_vec_near(b.error_state(1).gyro_fault_bias_radps, Vec3(0, 0, 0.2), 1e-15);
      } else if (in_saturation) {
        expect_vec_near(dg, Vec3(50.0, 0, 0), 1e-12);  // beyond the 34.9 rad/s full scale
      } else {
        EXPECT_EQ(dg, Vec3::Zero()) << "sensor " << k << " t " << t;
        EXPECT_EQ(da, Vec3::Zero()) << "sensor " << k << " t " << t;
      }
      if (in_magnet) {
        // East in the world, seen by each sensor in its own axes (the board is level, yaw 0).
        const Mat3 R_sb = b.placement(k).R_board_from_sensor.transpose();
        expect_vec_near(dm, R_sb * Vec3(15.0, 0, 0), 1e-9);
      } else {
        EXPECT_EQ(dm, Vec3::Zero()) << "sensor " << k << " t " << t;
      }
    }
  }
  EXPECT_GT(spike_count, 20);  // 1000 samples at 5 %: about 50
  EXPECT_LT(spike_count, 90);
  expect_vec_near(b.truth(6.5).disturbance_board_uT, Vec3(15.0, 0, 0), 1e-12);
  expect_vec_near(b.truth(7.5).disturbance_board_uT, Vec3::Zero(), 0.0);
}

TEST(BoardPhysics, ADipoleOnTheBoardGivesEachSensorItsOwnField) {
  SimulationParams p = ideal_params();
  p.sensors = thesis_board_sensors();
  SimulationParams with = p;
  FaultSpec dipole;
  dipole.sensor = -1;
  dipole.kind = FaultKind::mag_disturbance;
  dipole.start_s = 0.0;
  dipole.magnitude = 10.0;
  dipole.direction = Vec3::UnitZ();
  dipole.source_position_m = Vec3(-0.02, 0.0, 0.0);  // 2 cm beyond sensor 0
  with.faults = {dipole};
  BoardPhysics a(p), b(with);
  std::vector<double> extra;
  for (int k = 0; k < 4; ++k) {
    extra.push_back((b.sample(k, 1.0, 41, 41).field_uT - a.sample(k, 1.0, 41, 41).field_uT).norm());
  }
  // A moment along z, in the plane perpendicular to it: B = −m/r³, so |B| scales as 1/r³.
  EXPECT_NEAR(extra[0], 10.0, 1e-9);
  EXPECT_NEAR(extra[1], 10.0 * std::pow(0.02 / 0.0454, 3), 1e-9);
  EXPECT_GT(extra[0], extra[2]);
  EXPECT_GT(extra[2], extra[3]);
}

TEST(BoardPhysics, TemperatureWarmsUpSlowly) {
  SimulationParams p;
  p.environment.temperature_degC = 22.0;
  p.environment.temperature_warmup_degC = 8.0;
  p.environment.temperature_warmup_tau_s = 100.0;
  BoardPhysics board(p);
  EXPECT_NEAR(board.sample(0, 0.0, 41, 41).temperature_degC, 22.0, 1e-12);
  EXPECT_NEAR(board.sample(0, 100.0, 41, 41).temperature_degC, 22.0 + 8.0 * (1.0 - std::exp(-1.0)), 1e-12);
  EXPECT_NEAR(board.truth(1e5).temperature_degC, 30.0, 1e-9);
}

TEST(BoardPhysics, SwitchingToTumbleOnCommandKeepsTheAttitudeContinuous) {
  SimulationParams p = ideal_params();
  BoardPhysics board(p);
  board.sample(0, 3.0, 41, 41);
  // A switch asked for in the past takes effect at the latest sample.
  const std::optional<double> at = board.set_motion(*motion_preset("tumble"), 1.0);
  ASSERT_TRUE(at.has_value());
  EXPECT_DOUBLE_EQ(*at, 3.0);
  const BoardTruth before = board.truth(3.0 - 1e-9);
  const BoardTruth after = board.truth(3.0 + 1e-9);
  EXPECT_LT(before.q_world_from_board.angularDistance(after.q_world_from_board), 1e-9);
  EXPECT_GT(board.truth(10.0).angular_velocity_board_radps.norm(), 10.0 * kDeg);    // now tumbling
  expect_vec_near(board.sample(1, 2.0, 41, 41).accel_mps2, Vec3(0, 0, kG), 1e-12);  // the past is unchanged
}

TEST(BoardPhysics, SampleDoesNotAllocateAndRejectsBadIndices) {
  SimulationParams p;
  p.motion = *motion_preset("fast");
  FaultSpec spikes;
  spikes.sensor = -1;
  spikes.kind = FaultKind::spikes;
  p.faults = {spikes};
  BoardPhysics board(p);
  const long before = g_allocations.load();
  double sum = 0.0;
  for (int i = 0; i < 4000; ++i) {
    sum += board.sample(i % 4, 0.00025 * i, 41, 41).gyro_radps.norm();
  }
  EXPECT_EQ(g_allocations.load(), before);
  EXPECT_TRUE(std::isfinite(sum));
  const TransducerOutput bad = board.sample(7, 1.0, 41, 41);
  EXPECT_EQ(bad.gyro_radps, Vec3::Zero());
  EXPECT_EQ(board.sample(-1, 1.0, 41, 41).accel_mps2, Vec3::Zero());

  SimulationParams too_many;
  too_many.sensors.assign(fusion::kMaxSensors + 1, SensorPlacement{});
  EXPECT_THROW(BoardPhysics{too_many}, std::invalid_argument);
}

}  // namespace
}  // namespace imu::hal::sim
