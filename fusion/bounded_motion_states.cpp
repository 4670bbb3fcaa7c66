#include "fusion/bounded_motion_states.hpp"

#include <algorithm>
#include <cmath>

namespace imu::fusion {

void MotionStateModel::restart(EkfMat& P, MotionStates& m) const {
  P.middleRows<4>(6).setZero();
  P.middleCols<4>(6).setZero();
  if (bounded_) {
    m.velocity_xy_mps.setZero();
    m.position_xy_m.setZero();
    const double var = velocity_sigma_mps_ * velocity_sigma_mps_;
    P(6, 6) = var;
    P(7, 7) = var;
    const double pvar = position_sigma_m_ * position_sigma_m_;
    P(8, 8) = pvar;
    P(9, 9) = pvar;
  } else {
    m.lin_dir.setZero();
    const double lin_sigma = lin_floor_mps2_ / gravity_mps2_;
    P(6, 6) = lin_sigma * lin_sigma;
    P(7, 7) = lin_sigma * lin_sigma;
  }
}

}  // namespace imu::fusion
