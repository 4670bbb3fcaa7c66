// The estimator runs in the sampler's real-time thread: BoardEstimator::update allocates
// nothing, under every motion model, also through what motion_model auto does on travel (the
// waiting free filter's catch-up from its checkpoint, the switch, the hold, the switch back)
// and after a reset. Replaces the global operator new to count (a test executable of its own).
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "fusion/board_estimator.hpp"
#include "fusion/motion_switching_ekf.hpp"
#include "tests/support/allocation_counter.hpp"
#include "tests/support/random_draws.hpp"

namespace imu::fusion {
namespace {

using test::g_allocations;
using test::g_counting;

enum class Model { free, bounded, automatic };

struct RunResult {
  long allocations = 0;
  std::uint32_t switches = 0;
  long following_free = 0;
};

// A still board for 40 s, then 20 s pushed at 2 m/s² along board x (travel), then still again
// for 80 s (the hold passes and the bounded filter is followed once more), with a reset of the
// filter at 100 s; 100 Hz, sensors on the thesis grid.
RunResult run(Model model, int sensors) {
  BoardEstimatorParams params;
  params.array.sensor_count = sensors;
  for (int k = 0; k < sensors; ++k)
    params.array.geometry[static_cast<std::size_t>(k)].position_m = Vec3(0.0254 * (k % 2), 0.03556 * (k / 2), 0.0);
  if (model == Model::bounded) params.ekf = bounded_motion_params(params.ekf);
  if (model == Model::automatic) {
    params.switch_motion_model = true;
    params.motion_switching.travel_hold_s = 20.0;
  }
  BoardEstimator estimator(params);
  std::mt19937 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  // A Vec3, not Eigen's expression of one (which would refer to the lambda's temporary).
  auto noise = [&](double sigma) -> Vec3 { return sigma * imu::test::draw_vec3(n01, rng); };
  std::vector<ImuSample> cycle(static_cast<std::size_t>(sensors));
  RunResult r;
  for (int c = 0; c < 14000; ++c) {
    const double t = 0.01 * c;
    const bool pushed = t > 40.0 && t <= 60.0;
    for (ImuSample& s : cycle) {
      s.t_s = t;
      s.gyro_radps = Vec3(0.01, -0.02, 0.005) + noise(0.0017);
      s.accel_mps2 = Vec3(pushed ? 2.0 : 0.0, 0.0, 9.80665) + noise(0.03);
      s.field_uT = Vec3(0.0, 21.5, -44.0) + noise(0.6);
      s.has_gyro = s.has_accel = s.has_mag = true;
    }
    g_counting = true;
    if (c == 10000) estimator.reset_filter();
    const AttitudeEstimate& e = estimator.update(cycle);
    g_counting = false;
    r.following_free += e.motion_bounded ? 0 : 1;
    r.switches = e.motion_switches;
  }
  r.allocations = g_allocations.exchange(0);
  return r;
}

TEST(BoardEstimatorAllocation, NoUpdateAllocatesUnderAnyMotionModelThroughTravelAndAReset) {
  for (const int sensors : {1, 4}) {
    SCOPED_TRACE(sensors);
    EXPECT_EQ(run(Model::free, sensors).allocations, 0);
    EXPECT_EQ(run(Model::bounded, sensors).allocations, 0);
    const RunResult automatic = run(Model::automatic, sensors);
    EXPECT_EQ(automatic.allocations, 0);
    // The scenario did what it is for: travel taken, the free filter followed, then the bounded
    // one again after the hold.
    EXPECT_GE(automatic.switches, 2u);
    EXPECT_GT(automatic.following_free, 1000);
  }
}

// The counter counts: constructing an estimator with the waiting free filter allocates its ring.
TEST(BoardEstimatorAllocation, TheCounterSeesTheConstructorsRing) {
  BoardEstimatorParams params;
  params.switch_motion_model = true;
  g_allocations = 0;
  g_counting = true;
  { BoardEstimator estimator(params); }
  g_counting = false;
  EXPECT_GT(g_allocations.exchange(0), 0);
}

}  // namespace
}  // namespace imu::fusion
