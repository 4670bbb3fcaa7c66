// The fit for a magnetometer offset fixed to the board (fusion/mag_offset_tracker.hpp) on its
// own: known answers from a tumbling board, and the fields it must leave alone (a board that
// turns about one axis only, a field disturbed in the world, a world field that is not home).
#include "fusion/mag_offset_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>

#include "fusion/rotation.hpp"
#include "tests/support/random_draws.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kDt;

const Vec3 kHomeEnu_uT(0.0, 20.0, -44.0);  // 48 µT, dip 65.6°
const double kHomeNorm_uT = kHomeEnu_uT.norm();
const double kHomeDip_rad = std::atan2(44.0, 20.0);
const MagDisturbanceParams kTolerances;  // the detector's: 6 % of the norm, 10° of dip
const Vec3 kMagnet_uT(6.0, -3.0, 12.0);  // the offset of a magnet fixed to the board

// A board turning about all three axes (or about its z axis only, or holding still) at 100 Hz,
// its field read with 0.5 µT of white noise.
struct TurningBoard {
  bool about_z_only = false;
  bool still = false;
  Quat q = Quat::Identity();
  double t_s = 0.0;
  std::mt19937 rng{3};
  std::normal_distribution<double> n01{0.0, 1.0};

  void step() {
    const Vec3 w = still          ? Vec3::Zero()
                   : about_z_only ? Vec3(0.0, 0.0, 0.8)
                                  : Vec3(0.9 * std::sin(1.3 * t_s), 0.7 * std::sin(0.8 * t_s + 1.0), 0.6);
    q = (q * test::quat_from_rotation_vector(w * kDt)).normalized();
    t_s += kDt;
  }
  Vec3 read(const Vec3& field_world_uT, const Vec3& offset_uT) {
    return q.conjugate() * field_world_uT + offset_uT + 0.5 * test::draw_vec3(n01, rng);
  }
};

// Feeds `seconds` of refused readings; returns the samples that changed the offset.
int feed(const MagOffsetParams& p, MagOffsetState& s, TurningBoard& board, double seconds,
         const std::function<Vec3(double)>& field_world, const Vec3& offset_uT) {
  int changes = 0;
  const int n = static_cast<int>(std::lround(seconds / kDt));
  for (int i = 0; i < n; ++i) {
    board.step();
    const Vec3 m = board.read(field_world(board.t_s), offset_uT);
    if (mag_offset::add(p, s, board.q, m, kDt, kHomeNorm_uT, kHomeDip_rad, kTolerances)) ++changes;
  }
  return changes;
}

Vec3 home(double) { return kHomeEnu_uT; }

TEST(MagOffsetTracker, AnOffsetFixedToTheBoardIsFittedFromItsTurns) {
  const MagOffsetParams p;
  MagOffsetState s;
  TurningBoard board;
  EXPECT_GE(feed(p, s, board, 5.0, home, kMagnet_uT), 1);
  EXPECT_LT((s.offset_uT - kMagnet_uT).norm(), 0.3) << s.offset_uT.transpose();
  // Refitting the same offset changes nothing: the fit is taken only when it explains more.
  const Vec3 taken = s.offset_uT;
  EXPECT_EQ(feed(p, s, board, 5.0, home, kMagnet_uT), 0);
  EXPECT_EQ(s.offset_uT, taken);
}

TEST(MagOffsetTracker, NothingIsFittedBeforeTheFieldHasBeenRefusedForMinFit) {
  MagOffsetParams p;
  p.min_fit_s = 4.0;  // the board has turned enough by 3.2 s
  MagOffsetState s;
  TurningBoard board;
  EXPECT_EQ(feed(p, s, board, 3.9, home, kMagnet_uT), 0);
  EXPECT_TRUE(s.offset_uT.isZero(0.0));
  EXPECT_EQ(feed(p, s, board, 0.2, home, kMagnet_uT), 1) << "taken once min_fit_s has passed";
}

TEST(MagOffsetTracker, ABoardTurningAboutOneAxisLeavesTheOffsetUnknown) {
  const MagOffsetParams p;
  MagOffsetState s;
  TurningBoard board;
  board.about_z_only = true;
  EXPECT_EQ(feed(p, s, board, 20.0, home, kMagnet_uT), 0);
  EXPECT_TRUE(s.offset_uT.isZero(0.0));
}

TEST(MagOffsetTracker, AFieldDisturbedInTheWorldFitsNoOffset) {
  const MagOffsetParams p;
  TurningBoard board;
  // Iron nearby: the world field stronger and turned, the same for every attitude.
  MagOffsetState steady;
  const Vec3 changed = 1.3 * kHomeEnu_uT + Vec3(8.0, -5.0, 0.0);
  EXPECT_EQ(feed(
                p, steady, board, 20.0, [&](double) { return changed; }, Vec3::Zero()),
            0);
  EXPECT_TRUE(steady.offset_uT.isZero(0.0));
  // A magnet the board passes: a world field that changes with time.
  MagOffsetState passing;
  const auto passed = [](double t) {
    return Vec3(kHomeEnu_uT + 15.0 * Vec3(std::sin(0.9 * t), 0.0, std::cos(0.4 * t)));
  };
  EXPECT_EQ(feed(p, passing, board, 20.0, passed, Vec3::Zero()), 0);
  EXPECT_TRUE(passing.offset_uT.isZero(0.0));
}

TEST(MagOffsetTracker, AnOffsetWhoseWorldFieldIsNotTheHomeFieldIsNotTaken) {
  const MagOffsetParams p;
  MagOffsetState s;
  TurningBoard board;
  const Vec3 elsewhere = 1.2 * kHomeEnu_uT;  // an offset and a stronger field at once
  EXPECT_EQ(feed(
                p, s, board, 10.0, [&](double) { return elsewhere; }, kMagnet_uT),
            0);
  EXPECT_TRUE(s.offset_uT.isZero(0.0));
}

TEST(MagOffsetTracker, AnOffsetThatIsGoneIsDroppedOnceTheRawFieldFitsAgain) {
  const MagOffsetParams p;
  MagOffsetState s;
  TurningBoard board;
  feed(p, s, board, 5.0, home, kMagnet_uT);
  ASSERT_FALSE(s.offset_uT.isZero(0.0));
  // The magnet is taken off: the field read with the offset taken out is refused, and the raw
  // readings fit no offset at all.
  mag_offset::restart(s);
  EXPECT_GE(feed(p, s, board, 5.0, home, Vec3::Zero()), 1);
  EXPECT_TRUE(s.offset_uT.isZero(0.0)) << s.offset_uT.transpose();
}

// kMagnet_uT fitted on the tumbling board, the fit's sums restarted (the corrected field was
// clean until now), and then the board holding still or turning about its z axis only.
struct FittedMagnet {
  MagOffsetState state;
  TurningBoard board;
};
FittedMagnet magnet_fitted_then(const MagOffsetParams& p, bool about_z_only) {
  FittedMagnet f;
  feed(p, f.state, f.board, 5.0, home, kMagnet_uT);
  mag_offset::restart(f.state);
  f.board.still = !about_z_only;
  f.board.about_z_only = about_z_only;
  return f;
}

TEST(MagOffsetTracker, AnOffsetTakenOffIsDroppedWithoutTurningOnceTheRawFieldIsHome) {
  // No offset fits no parameter: the raw field read as the home field says the magnet is gone
  // without the turning a fit needs, as soon as min_fit_s of refused field has been seen.
  const MagOffsetParams p;
  for (const bool about_z_only : {false, true}) {
    FittedMagnet f = magnet_fitted_then(p, about_z_only);
    ASSERT_FALSE(f.state.offset_uT.isZero(0.0));
    EXPECT_EQ(feed(p, f.state, f.board, 0.9 * p.min_fit_s, home, Vec3::Zero()), 0) << about_z_only;
    EXPECT_EQ(feed(p, f.state, f.board, 0.2 * p.min_fit_s, home, Vec3::Zero()), 1) << about_z_only;
    EXPECT_TRUE(f.state.offset_uT.isZero(0.0)) << about_z_only;
  }
}

TEST(MagOffsetTracker, AnOffsetStillThereIsKeptWhileTheBoardHoldsStillOrTurnsAboutOneAxis) {
  // The same test must not drop a magnet that is still attached (its field refused for another
  // reason, a moment outside the tolerances): the raw field is then the home field plus the
  // offset turned into the world, which is not home.
  const MagOffsetParams p;
  for (const bool about_z_only : {false, true}) {
    FittedMagnet f = magnet_fitted_then(p, about_z_only);
    const Vec3 taken = f.state.offset_uT;
    ASSERT_FALSE(taken.isZero(0.0));
    EXPECT_EQ(feed(p, f.state, f.board, 10.0, home, kMagnet_uT), 0) << about_z_only;
    EXPECT_EQ(f.state.offset_uT, taken) << about_z_only;
  }
}

TEST(MagOffsetTracker, AZeroWindowTracksNothing) {
  MagOffsetParams p;
  p.window_s = 0.0;
  MagOffsetState s;
  TurningBoard board;
  EXPECT_EQ(feed(p, s, board, 5.0, home, kMagnet_uT), 0);
  EXPECT_EQ(s.weight, 0.0);
}

}  // namespace
}  // namespace imu::fusion
