// Magnetometer updates of the attitude filter: the field as a heading pseudo-measurement whose
// gain is restricted to heading, bias and the field's age (state 11), against the reference that
// fusion/mag_disturbance_detector.hpp keeps, with an adaptive model std, a gate and
// re-acquisition; then its dip against the home field's (state 10), a tilt reference. A refused
// field is fitted for an offset fixed to the board (fusion/mag_offset_tracker.hpp), which every
// reading then has taken out. docs/design/attitude-filter.md derives the model.
#include <algorithm>
#include <array>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_ekf_math.hpp"
#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"

namespace imu::fusion {

bool AttitudeEkf::update_mag(const Vec3& field_uT, double field_noise_var_uT2) {
  AttitudeEkfState& s = state_;
  s.mag_used = false;
  if (!finite3(field_uT) || !s.initialised || s.lost) return false;
  if (params_.mag.skip_repeated && field_uT == s.mag_last_field_uT) return false;
  s.mag_last_field_uT = field_uT;
  const double dt = s.dt_since_mag_s;
  s.dt_since_mag_s = 0.0;
  rest_detector::update_field(params_.rest, s.rest, field_uT, dt);
  const double var =
      field_noise_var_uT2 > 0.0 ? field_noise_var_uT2 : params_.mag.noise_sigma_uT * params_.mag.noise_sigma_uT;
  const FieldInWorld f = field_in_world(field_uT - s.mag_offset.offset_uT);
  if (f.norm_uT < 1.0) return false;  // no field worth the name (a dead sensor reads zeros)
  if (!s.heading_initialised) {
    initialise_heading(f.field_uT);
    ++s.reset_counter;  // the heading snaps to the field: the output jumps
    return false;
  }
  const bool clean =
      mag_disturbance::update(params_.mag, s.mag, f.field_uT, f.norm_uT, f.dip_rad, dt, params_.declination_rad);
  track_field_offset(field_uT, f.age_s, dt, clean);
  update_mag_model_sigma(f.norm_uT, f.dip_rad, var, dt);
  if (!clean) return false;
  if (!fuse_heading(f, var, dt)) return false;
  fuse_dip(f, var);
  mag_disturbance::learn(params_.mag, s.mag, f.norm_uT, f.dip_rad, dt, std::sqrt(std::max(0.0, mean_tilt_var())));
  s.mag_used = true;
  return true;
}

AttitudeEkf::FieldInWorld AttitudeEkf::field_in_world(const Vec3& field_board_uT) const {
  // The field was measured mag.age_s ago: express it with the attitude of that instant.
  const AttitudeEkfState& s = state_;
  FieldInWorld f;
  f.age_s = mag_age_in_use_s();
  f.field_uT = to_world_at_age(field_board_uT, f.age_s);
  const Vec3& m = f.field_uT;
  f.norm_uT = m.norm();
  f.horizontal_uT = std::sqrt(m.x() * m.x() + m.y() * m.y());  // µT: no overflow to guard against
  f.dip_rad = atan2_nonnegative_x(-m.z(), f.horizontal_uT);
  f.bias_jacobian = bias_jacobian_at_age(f.age_s);
  // An older instant turns the world field by −ω_w per second.
  f.turn_per_age_uT = -(s.q_enu_from_board * s.rate_radps).cross(m);
  return f;
}

void AttitudeEkf::track_field_offset(const Vec3& field_uT, double age_s, double dt, bool clean) {
  // While the field is refused, the raw readings and the gyro-held attitudes of their instants
  // are fitted for an offset fixed to the board. A field clean enough to be fused ends the fit,
  // keeping the offset; a moment within the tolerances does not (an offset fixed to the board
  // moves the field's norm and dip with the attitude, through the tolerances and out again).
  AttitudeEkfState& s = state_;
  if (clean) {
    if (s.mag_offset.weight > 0.0) mag_offset::restart(s.mag_offset);
    return;
  }
  const Quat q_then =
      age_s > 0.0 ? Quat(s.q_enu_from_board * s.history.then_from_now(age_s, s.rate_radps)) : s.q_enu_from_board;
  mag_offset::add(params_.mag.offset, s.mag_offset, q_then, field_uT, dt, s.mag.home_norm_uT, s.mag.home_dip_rad,
                  params_.mag);
}

void AttitudeEkf::update_mag_model_sigma(double norm, double dip, double var, double dt) {
  // A distortion that bends the heading by ε also moves the relative norm and the dip by ~ε.
  AttitudeEkfState& s = state_;
  const double dn = (norm - s.mag.ref_norm_uT) / std::max(s.mag.ref_norm_uT, 1.0);
  const double dd = wrap_pi(dip - s.mag.ref_dip_rad);
  const double dev2 = dn * dn + dd * dd;
  if (!s.mag_dev_valid) {
    s.mag_dev_ms = dev2;
    s.mag_dev_valid = true;
  }
  const double a_dev = dt / (params_.mag.steady_tau_s + dt);
  s.mag_dev_ms += a_dev * (dev2 - s.mag_dev_ms);
  // Sensor noise alone: var/|m|² in the relative norm and about the same in the dip.
  const double excess = std::max(0.0, s.mag_dev_ms - 2.0 * var / (norm * norm));
  s.mag_model_sigma_rad = std::clamp(params_.mag.model_gain * std::sqrt(excess), params_.mag.model_min_sigma_rad,
                                     std::max(params_.mag.model_max_sigma_rad, params_.mag.model_min_sigma_rad));
}

bool AttitudeEkf::fuse_heading(const FieldInWorld& f, double var, double dt) {
  AttitudeEkfState& s = state_;
  const Vec3& m_w = f.field_uT;
  // field_heading(m_w) − reference, as the heading of the field turned back by the reference.
  const double innov = atan2_near_zero(m_w.x() * s.mag.ref_heading_cos - m_w.y() * s.mag.ref_heading_sin,
                                       m_w.y() * s.mag.ref_heading_cos + m_w.x() * s.mag.ref_heading_sin);
  const double h_safe = std::max(f.horizontal_uT, 1.0);
  const double g_age = heading_rate_per_age(f);
  const double timing_std = params_.mag.timing_s * g_age;
  const double model_std = s.mag_model_sigma_rad;
  double r = var / (h_safe * h_safe) + model_std * model_std + timing_std * timing_std;
  // Tilt errors leak into the field's horizontal projection by tan(dip): H's tilt columns.
  const Eigen::Vector2d coupling = heading_tilt_coupling(m_w);
  // P·Hᵀ with H = [c_x, c_y, 1, h_b, 0…, −g]: the tilt seen through the field (c = coupling), the
  // heading at the field's instant, whose error carries the bias error since then (h_b = row z
  // of bias_jacobian_at_age), and the age's error (a field older than taken for turns the
  // heading seen by −g per second). With the tilt in H, the correlations the accelerometer built
  // between tilt, heading and bias decide how much of the innovation is the heading's; with the
  // age in P, a turn whose rate holds (g constant) leaves heading and age the ambiguity they are.
  EkfVec p = s.P.col(2);
  p.noalias() += s.P.leftCols<2>() * coupling;
  double hph = p[2] + coupling.dot(p.head<2>());
  if (f.age_s > 0.0) add_bias_columns(f.bias_jacobian.row(2).transpose(), p, hph);
  add_age_column(-g_age, p, hph);
  const double S = hph + r;
  if (innov * innov > params_.mag.gate_chi2 * S) {
    s.mag_gated_s += dt;
    if (s.mag_gated_s > params_.mag.reacquire_s) {
      // A clean field (right norm and dip) refused for this long: the heading is what is
      // wrong. Re-acquire it from the field against the current reference; a counted jump.
      const double delta = innov;
      s.q_enu_from_board = (quat_about_z(delta) * s.q_enu_from_board).normalized();
      set_snapped_heading_covariance(quat_about_z(delta) * m_w,
                                     params_.mag.reacquire_sigma_rad * params_.mag.reacquire_sigma_rad);
      s.mag_gated_s = 0.0;
      ++s.reset_counter;
    }
    return false;
  }
  s.mag_gated_s = 0.0;
  // The bias gain only along the bias direction the heading has integrated: the board's up
  // over the attitudes since the heading was last fixed (heading_bias_sensitivity_s), which is
  // the present up only while the board holds its attitude. A part across it, through the bias's
  // correlation with the tilt, would turn the tilt by way of the bias.
  EkfVec gain_basis = p;
  const Vec3& sensitivity = s.heading_bias_sensitivity_s;
  const double sensitivity_norm = sensitivity.norm();
  if (sensitivity_norm > 0.0) {
    const Vec3 d = sensitivity / sensitivity_norm;
    gain_basis.segment<3>(3) = d * d.dot(p.segment<3>(3));
  } else {
    gain_basis.segment<3>(3).setZero();
  }
  apply_heading_update(p, gain_basis, S, innov);
  // The update removed the share p[2]/S of the heading error, and with it of the bias's and the
  // scale error's imprints.
  keep_heading_sensitivities(std::clamp(1.0 - p[2] / S, 0.0, 1.0));
  return true;
}

void AttitudeEkf::start_field_dip(const Vec3& m_w, double dip_rad) {
  // The dip seen now is the home field's, through the tilt error e: its error is −a·e plus the
  // field's noise (a: the horizontal axis across the field, fuse_dip).
  AttitudeEkfState& s = state_;
  const double h = std::hypot(m_w.x(), m_w.y());
  const Eigen::Vector2d a = axis_across_field(m_w, h);
  s.field_dip_rad = dip_rad;
  const double noise_std = params_.mag.noise_sigma_uT / std::max(m_w.norm(), 1.0);
  EkfVec row = -(s.P.leftCols<2>() * a);
  row[kFieldDipState] = a.dot(s.P.topLeftCorner<2, 2>() * a) + noise_std * noise_std;
  s.P.row(kFieldDipState) = row.transpose();
  s.P.col(kFieldDipState) = row;
}

void AttitudeEkf::fuse_dip(const FieldInWorld& f, double var) {
  // A tilt error e turns the world field about a = (m_y, −m_x, 0)/h, the horizontal axis across
  // it, and raises its dip by a·e: innovation = home dip − dip seen = −δdip − a·e, so
  // H = [−aᵀ, −aᵀ·J_age, 0…, −1, d] (J_age: the bias error since the field's instant, as for the
  // heading; d: the dip's rate per age, for the age's error). Unlike the heading's, the gain is
  // full: the dip is the one the tilt must give.
  AttitudeEkfState& s = state_;
  // The state is the home field's dip: another field's says nothing of it.
  if (!params_.mag.dip_corrects_tilt || !s.mag.ref_is_home) return;
  const Eigen::Vector2d a = axis_across_field(f.field_uT, f.horizontal_uT);
  const double innov = wrap_pi(s.field_dip_rad - f.dip_rad);
  const double dip_rate = dip_rate_per_age(f);
  const double timing_std = params_.mag.timing_s * dip_rate;
  const double model_std = s.mag_model_sigma_rad;
  const double r = var / (f.norm_uT * f.norm_uT) + model_std * model_std + timing_std * timing_std;
  EkfVec p = -(s.P.leftCols<2>() * a) - s.P.col(kFieldDipState);
  double hph = -a.dot(p.head<2>()) - p[kFieldDipState];
  if (f.age_s > 0.0) add_bias_columns(-(f.bias_jacobian.topRows<2>().transpose() * a), p, hph);
  add_age_column(dip_rate, p, hph);  // a field older than taken for shows the dip of that instant
  const double S = hph + r;
  if (innov * innov > params_.mag.gate_chi2 * S) return;
  EkfVec k = p * (1.0 / S);
  const Vec3 bias_scale = bias_gain_scale(k.segment<3>(3) * innov);
  if ((bias_scale.array() < 1.0).any()) {
    // Joseph form, exact for the bias rows the bound scaled:
    // P − k·pᵀ − p·kᵀ + S·k·kᵀ = P − [k, p]·[p − S·k, k]ᵀ.
    k.segment<3>(3) = k.segment<3>(3).cwiseProduct(bias_scale);
    Eigen::Matrix<double, kEkfStates, 2> U;
    Eigen::Matrix<double, kEkfStates, 2> V;
    U << k, p;
    V << p - S * k, k;
    subtract_symmetric(s.P, U, V);
  } else {
    subtract_symmetric(s.P, k, p);
  }
  apply_correction(k * innov);
}

double AttitudeEkf::dip_rate_per_age(const FieldInWorld& f) {
  // The dip atan2(−m_z, h) changes by (−h·dm_z + m_z·dh)/|m|² with dh = (m_x·dm_x + m_y·dm_y)/h.
  const Vec3& m = f.field_uT;
  const Vec3& dm = f.turn_per_age_uT;
  const double h = std::max(f.horizontal_uT, 1e-9);
  const double dh = (m.x() * dm.x() + m.y() * dm.y()) / h;
  return (-h * dm.z() + m.z() * dh) / std::max(m.squaredNorm(), 1.0);
}

void AttitudeEkf::add_bias_columns(const Vec3& h_b, EkfVec& p, double& hph) const {
  const EkfVec p_bias = state_.P.middleCols<3>(3) * h_b;  // its rows 3-5: P_bb·h_b
  hph += 2.0 * h_b.dot(p.segment<3>(3)) + h_b.dot(p_bias.segment<3>(3));
  p += p_bias;
}

void AttitudeEkf::add_age_column(double h_a, EkfVec& p, double& hph) const {
  const EkfMat& P = state_.P;
  hph += 2.0 * h_a * p[kMagAgeState] + h_a * h_a * P(kMagAgeState, kMagAgeState);
  p += h_a * P.col(kMagAgeState);
}

double AttitudeEkf::mag_age_in_use_s() const { return std::max(0.0, params_.mag.age_s + state_.mag_age_offset_s); }

double AttitudeEkf::heading_rate_per_age(const FieldInWorld& f) {
  // The field heading atan2(m_x, m_y) changes by (m_y·dm_x − m_x·dm_y)/h².
  const Vec3& m = f.field_uT;
  const Vec3& dm = f.turn_per_age_uT;
  const double h2 = std::max(m.x() * m.x() + m.y() * m.y(), 1.0);
  return (m.y() * dm.x() - m.x() * dm.y()) / h2;
}

void AttitudeEkf::apply_heading_update(const EkfVec& p, const EkfVec& gain_basis, double S, double innov) {
  AttitudeEkfState& s = state_;
  // Gain restricted to heading, bias and the field's age (Schmidt-style); the Joseph form keeps
  // P right for the suboptimal gain: P' = P - k p^T - p k^T + S k k^T, p = P·H^T.
  EkfVec k = EkfVec::Zero();
  k.segment<4>(2) = gain_basis.segment<4>(2) * (1.0 / S);
  k[kMagAgeState] = gain_basis[kMagAgeState] / S;
  if (k[3] != 0.0 || k[4] != 0.0 || k[5] != 0.0) {
    // The Joseph form below is exact for any gain: bounding the bias rows needs nothing else.
    k.segment<3>(3) = k.segment<3>(3).cwiseProduct(bias_gain_scale(k.segment<3>(3) * innov));
  }
  // An entry of P changes only where k is non-zero in its row or its column: the rows of the
  // gain's non-zero entries, mirrored into their columns. Each entry is written in a form
  // symmetric in (i, j), so P stays exactly symmetric.
  std::array<bool, kEkfStates> gain_row{};
  for (int i = 0; i < kEkfStates; ++i) gain_row[static_cast<std::size_t>(i)] = k[i] != 0.0;
  for (int i = 0; i < kEkfStates; ++i) {
    if (!gain_row[static_cast<std::size_t>(i)]) continue;
    for (int j = 0; j < kEkfStates; ++j) {
      if (j < i && gain_row[static_cast<std::size_t>(j)]) continue;  // done as row j
      s.P(i, j) -= k[i] * p[j] + p[i] * k[j] - S * (k[i] * k[j]);
      s.P(j, i) = s.P(i, j);
    }
  }
  apply_correction(k * innov);
}

}  // namespace imu::fusion
