// World frames: ENU (x east, y north, z up; the project default) and NED (x north, y east,
// z down). The filter works in ENU internally; these convert its outputs.
#pragma once

#include "fusion/types.hpp"

namespace imu::fusion {

enum class WorldFrame { enu, ned };

// q_ned_from_enu: the rotation swapping x/y and flipping z (a 180° turn about (1,1,0)/√2).
inline Quat q_ned_from_enu() {
  constexpr double kInvSqrt2 = 0.70710678118654752440;
  return Quat(0.0, kInvSqrt2, kInvSqrt2, 0.0);
}

inline Mat3 R_ned_from_enu() {
  Mat3 R;
  R << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  return R;
}

// q_world_from_board in `frame`, given q_enu_from_board.
inline Quat to_world_frame(const Quat& q_enu_from_board, WorldFrame frame) {
  return frame == WorldFrame::enu ? q_enu_from_board : (q_ned_from_enu() * q_enu_from_board).normalized();
}

// q_enu_from_board, given q_world_from_board in `frame` (NED -> ENU uses the same rotation:
// it is its own inverse).
inline Quat from_world_frame(const Quat& q_world_from_board, WorldFrame frame) {
  return frame == WorldFrame::enu ? q_world_from_board : (q_ned_from_enu() * q_world_from_board).normalized();
}

// A world-frame vector or covariance in `frame`, given it in ENU.
inline Vec3 to_world_frame(const Vec3& v_enu, WorldFrame frame) {
  return frame == WorldFrame::enu ? v_enu : Vec3(v_enu.y(), v_enu.x(), -v_enu.z());
}
inline Mat3 covariance_to_world_frame(const Mat3& P_enu, WorldFrame frame) {
  if (frame == WorldFrame::enu) return P_enu;
  const Mat3 R = R_ned_from_enu();
  return R * P_enu * R.transpose();
}

}  // namespace imu::fusion
