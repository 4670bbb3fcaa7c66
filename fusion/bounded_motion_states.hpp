// The attitude filter's error-state layout, and what its states 6-9 mean under each motion
// model (docs/design/attitude-filter.md):
//   0-2  attitude error, world-frame rotation vector (rad)
//   3-5  gyro bias error, board axes (rad/s)
//   free model:    6-7 horizontal linear acceleration / g left in the low-passed
//                  accelerometer direction (first-order Gauss–Markov); 8-9 unused
//   bounded model: 6-7 horizontal world velocity (m/s); 8-9 horizontal world position (m)
//   10   error of the home field's dip below the horizon (rad): the field as a tilt reference
//   11   error of the field's age in use (s): how much older the field is than the filter takes it for
//   12   error of the accelerometer's delay in use (s): how much older its reading is than taken for
// MotionStateModel is the one place that knows which: the filter asks it to start, correct,
// propagate and hand over those states.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "fusion/types.hpp"

namespace imu::fusion {

inline constexpr int kEkfStates = 13;
inline constexpr int kFieldDipState = 10;
inline constexpr int kMagAgeState = 11;
inline constexpr int kAccelDelayState = 12;
using EkfMat = Eigen::Matrix<double, kEkfStates, kEkfStates>;
using EkfVec = Eigen::Matrix<double, kEkfStates, 1>;

// Nominal values of states 6-9.
struct MotionStates {
  // Free model: horizontal world-frame linear acceleration / g in the low-passed direction.
  Eigen::Vector2d lin_dir = Eigen::Vector2d::Zero();
  // Bounded model: horizontal world velocity and position (from where the model last started).
  Eigen::Vector2d velocity_xy_mps = Eigen::Vector2d::Zero();
  Eigen::Vector2d position_xy_m = Eigen::Vector2d::Zero();
  std::uint32_t motion_resets = 0;  // motions the bounded model refused as not sway
  // Gauss–Markov transition exp(−dt/lin_corr_s) for the last dt (recomputed when dt changes).
  double lin_phi_dt_s = 0.0;
  double lin_phi = 1.0;
};

class MotionStateModel {
 public:
  // bounded: the bounded-motion model with these priors (position_sigma_m 0: velocity only);
  // otherwise the free model's linear-acceleration state with this floor and correlation time.
  MotionStateModel(bool bounded, double velocity_sigma_mps, double position_sigma_m, double lin_floor_mps2,
                   double lin_corr_s, double gravity_mps2)
      : bounded_(bounded),
        velocity_sigma_mps_(velocity_sigma_mps),
        position_sigma_m_(position_sigma_m),
        lin_floor_mps2_(lin_floor_mps2),
        lin_corr_s_(lin_corr_s),
        gravity_mps2_(gravity_mps2) {}

  bool bounded() const { return bounded_; }
  // The position (states 8, 9) is tracked only in the bounded model with a position bound;
  // otherwise their rows of P stay zero.
  bool tracks_position() const { return bounded_ && position_sigma_m_ > 0.0; }

  // States 6-9 back to zero with their prior covariance, uncorrelated with the rest (at
  // initialisation, after a motion that is not sway, when taking over another model's state).
  void restart(EkfMat& P, MotionStates& m) const;
  // Adds the correction dx's states 6-9.
  void correct(const EkfVec& dx, MotionStates& m) const;
  // Propagation over dt_s, in three steps the covariance propagation interleaves: the
  // transition φ for dt_s; its decay of columns 0-2 of P·Φᵀ (rows 6-7 of X); its decay of
  // the rest of rows and columns 6-7 and the process noise. The bounded model does nothing
  // here: its prior acts in its accelerometer update.
  void update_transition(double dt_s, MotionStates& m) const;
  void decay_attitude_columns(Eigen::Matrix<double, kEkfStates, 3>& X, const MotionStates& m) const;
  void decay(EkfMat& P, MotionStates& m) const;

 private:
  bool bounded_;
  double velocity_sigma_mps_;
  double position_sigma_m_;
  double lin_floor_mps2_;
  double lin_corr_s_;
  double gravity_mps2_;
};

// Called on every sample: inline.
inline void MotionStateModel::correct(const EkfVec& dx, MotionStates& m) const {
  if (bounded_) {
    m.velocity_xy_mps += dx.segment<2>(6);
    m.position_xy_m += dx.segment<2>(8);
  } else {
    m.lin_dir += dx.segment<2>(6);
  }
}

inline void MotionStateModel::update_transition(double dt_s, MotionStates& m) const {
  // exp only when the sample period changes (rarely); lin_phi and lin_phi_dt_s change
  // together, so a free filter that takes over a bounded one's state finds a φ of its dt.
  if (!bounded_ && dt_s != m.lin_phi_dt_s) {
    m.lin_phi = std::exp(-dt_s / std::max(lin_corr_s_, 1e-3));
    m.lin_phi_dt_s = dt_s;
  }
}

inline void MotionStateModel::decay_attitude_columns(Eigen::Matrix<double, kEkfStates, 3>& X,
                                                     const MotionStates& m) const {
  if (!bounded_) X.middleRows<2>(6) *= m.lin_phi;
}

inline void MotionStateModel::decay(EkfMat& P, MotionStates& m) const {
  if (bounded_) return;
  const double phi = m.lin_phi;
  const double g = gravity_mps2_;
  // Stationary variance of the Gauss–Markov state: the floor.
  const double lin_var = (lin_floor_mps2_ * lin_floor_mps2_) / (g * g);
  // Rows and columns 6-7 against the bias and the field's dip (the attitude's in
  // decay_attitude_columns; 8-9 are zero in this model), and the 6-7 block by φ².
  P.block<3, 2>(3, 6) *= phi;
  P.block<2, 3>(6, 3) *= phi;
  P.block<1, 2>(kFieldDipState, 6) *= phi;
  P.block<2, 1>(6, kFieldDipState) *= phi;
  P.block<2, 2>(6, 6) *= phi * phi;
  P.block<2, 2>(6, 6).diagonal().array() += lin_var * (1.0 - phi * phi);
  m.lin_dir *= phi;
}

}  // namespace imu::fusion
