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

void MotionStateModel::correct(const EkfVec& dx, MotionStates& m) const {
  if (bounded_) {
    m.velocity_xy_mps += dx.segment<2>(6);
    m.position_xy_m += dx.segment<2>(8);
  } else {
    m.lin_dir += dx.segment<2>(6);
  }
}

void MotionStateModel::update_transition(double dt_s, MotionStates& m) const {
  // exp only when the sample period changes (rarely); lin_phi and lin_phi_dt_s change
  // together, so a free filter that takes over a bounded one's state finds a φ of its dt.
  if (!bounded_ && dt_s != m.lin_phi_dt_s) {
    m.lin_phi = std::exp(-dt_s / std::max(lin_corr_s_, 1e-3));
    m.lin_phi_dt_s = dt_s;
  }
}

void MotionStateModel::decay_attitude_columns(Eigen::Matrix<double, kEkfStates, 3>& X, const MotionStates& m) const {
  if (!bounded_) X.middleRows<2>(6) *= m.lin_phi;
}

void MotionStateModel::decay(EkfMat& P, MotionStates& m) const {
  if (bounded_) return;
  const double phi = m.lin_phi;
  const double g = gravity_mps2_;
  // Stationary variance of the Gauss–Markov state: the floor.
  const double lin_var = (lin_floor_mps2_ * lin_floor_mps2_) / (g * g);
  P.block<3, 2>(3, 6) *= phi;
  P.block<2, 3>(6, 3) *= phi;
  P.block<2, 2>(6, 6) *= phi * phi;
  P.block<2, 2>(6, 6).diagonal().array() += lin_var * (1.0 - phi * phi);
  m.lin_dir *= phi;
}

}  // namespace imu::fusion
