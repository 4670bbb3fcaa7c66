#include "fusion/sensor_array.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

#include "fusion/lever_arm.hpp"
#include "fusion/sensor_voting.hpp"

namespace imu::fusion {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// What an operator reads of a sensor's share of the combination is its mean over about this
// long, s: an AK8963 read that finds no new measurement leaves the sensor out of one cycle's
// field, not out of the figure.
constexpr double kShareAveraging_s = 1.0;
// Variance standing for "ω̇ unknown" (first samples, after a gap): (10⁴ rad/s²)².
constexpr double kUnknownAngularAccelVar = 1e8;

std::size_t idx(Quantity q) { return static_cast<std::size_t>(q); }
std::size_t uk(int k) { return static_cast<std::size_t>(k); }

bool finite_positive(double x) { return x > 0.0 && std::isfinite(x); }

void enter_state(ChannelHealth& h, SensorState state, FaultKind fault, double t_s) {
  const bool changed = h.state != state || h.fault != fault;
  if (h.state != state) h.state_since_t_s = t_s;
  if (changed && fault != FaultKind::none) {
    h.last_fault = fault;
    h.fault_t_s = t_s;
  }
  h.state = state;
  h.fault = fault;
}

void exclude(ChannelHealth& h, FaultKind fault, double t_s) {
  if (h.state != SensorState::excluded) ++h.exclusions;
  enter_state(h, SensorState::excluded, fault, t_s);
  h.consecutive_agreements = 0;
}

// Scales d down to the norm limit (a Huber-like clip that keeps one wild sample from
// dominating an exponential mean).
Vec3 clipped(const Vec3& d, double limit_sq) {
  const double n2 = d.squaredNorm();
  if (!(n2 > limit_sq) || !(limit_sq > 0.0)) return d;
  return d * std::sqrt(limit_sq / n2);
}

// χ² of a value against the linear extrapolation of the channel's own last two values.
double jump_chi2(const ChannelState& c, const Vec3& value, double var, double t_s) {
  if (c.history_count < 2) return -1.0;
  const double h1 = c.history_t_s[1] - c.history_t_s[0];
  const double h2 = t_s - c.history_t_s[1];
  if (!(h1 > 0.0) || !(h2 > 0.0)) return -1.0;
  const double rho = h2 / h1;
  const Vec3 predicted = c.history[1] + (c.history[1] - c.history[0]) * rho;
  const double var_p = var * (1.0 + (1.0 + rho) * (1.0 + rho) + rho * rho);
  return (value - predicted).squaredNorm() / var_p;
}

void push_history(ChannelState& c, const Vec3& value, double t_s, double max_gap_s) {
  if (c.history_count > 0 &&
      !(t_s - c.history_t_s[uk(c.history_count - 1)] <= max_gap_s && t_s > c.history_t_s[uk(c.history_count - 1)])) {
    c.history_count = 0;
  }
  if (c.history_count == 2) {
    c.history[0] = c.history[1];
    c.history_t_s[0] = c.history_t_s[1];
    c.history_count = 1;
  }
  c.history[uk(c.history_count)] = value;
  c.history_t_s[uk(c.history_count)] = t_s;
  ++c.history_count;
}

bool fused(VoteOutcome o) { return o == VoteOutcome::included || o == VoteOutcome::ambiguous; }

// A fused sensor's weight in the consensus, the inverse-variance mean: consensus_var / var_k
// (consensus_var = 1 / Σ 1/var_j over the fused), at most 1; 0 without a variance.
double consensus_share(const VoteResult& vote, double var_k) {
  return var_k > 0.0 ? std::min(1.0, vote.consensus_var / var_k) : 0.0;
}

}  // namespace

const char* to_string(SensorState state) {
  switch (state) {
    case SensorState::ok: return "ok";
    case SensorState::suspect: return "suspect";
    case SensorState::excluded: return "excluded";
    case SensorState::missing: return "missing";
  }
  return "unknown";
}

const char* to_string(FaultKind kind) {
  switch (kind) {
    case FaultKind::none: return "none";
    case FaultKind::outlier: return "outlier";
    case FaultKind::bias_step: return "bias_step";
    case FaultKind::stuck: return "stuck";
    case FaultKind::dropout: return "dropout";
    case FaultKind::disagreement: return "disagreement";
    case FaultKind::learning: return "learning";
  }
  return "unknown";
}

const char* validate(const SensorArrayParams& p) {
  if (p.sensor_count < 1 || p.sensor_count > kMaxSensors) return "sensor_count must be 1..8";
  for (int k = 0; k < p.sensor_count; ++k) {
    const SensorGeometry& g = p.geometry[uk(k)];
    if (!g.position_m.allFinite() || !g.R_board_from_sensor.allFinite()) return "sensor geometry must be finite";
    const Mat3& R = g.R_board_from_sensor;
    if ((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0.0)
      return "R_board_from_sensor must be a rotation";
    const SensorNoise& n = p.noise[uk(k)];
    if (!finite_positive(n.gyro_var_radps2) || !finite_positive(n.accel_var_mps2sq) ||
        !finite_positive(n.field_var_uT2))
      return "noise variances must be positive and finite";
    const SensorRange& r = p.range[uk(k)];
    if (!finite_positive(r.gyro_range_radps) || !finite_positive(r.accel_range_mps2) ||
        !finite_positive(r.field_lsb_uT))
      return "sensor ranges must be positive and finite";
    const double time_var = p.gyro_time_var_s2[uk(k)];
    if (!(time_var >= 0.0) || !std::isfinite(time_var)) return "gyro_time_var_s2 must be >= 0 and finite";
  }
  for (const ChannelParams* c : {&p.gyro, &p.accel, &p.mag}) {
    if (!finite_positive(c->reject_chi2) || !finite_positive(c->step_chi2))
      return "reject_chi2 and step_chi2 must be positive";
    if (!(c->tolerance >= 0.0)) return "tolerance must be >= 0";
    if (!finite_positive(c->step_time_constant_s) || !finite_positive(c->missing_timeout_s) ||
        !finite_positive(c->bias_time_constant_s))
      return "time constants and timeouts must be positive";
    if (!(c->stuck_min_duration_s >= 0.0)) return "stuck_min_duration_s must be >= 0";
  }
  if (p.warmup_samples < 1) return "warmup_samples must be >= 1";
  if (p.exclude_after_rejections < 1) return "exclude_after_rejections must be >= 1";
  if (!(p.suspect_clear_s >= 0.0) || !(p.recovery_time_s >= 0.0)) return "suspect/readmit times must be >= 0";
  if (!finite_positive(p.max_gap_s)) return "max_gap_s must be positive";
  if (!(p.angular_accel_lowpass_hz >= 0.0) || !(p.angular_accel_model_var_radps2sq >= 0.0))
    return "angular-acceleration settings must be >= 0";
  if (!(p.attribution_ratio >= 1.0)) return "attribution_ratio must be >= 1";
  if (!(p.max_noise_scale >= 1.0)) return "max_noise_scale must be >= 1";
  if (!(p.accel_bias_max_rate_radps >= 0.0)) return "accel_bias_max_rate_radps must be >= 0";
  return nullptr;
}

// ---- Working data of a cycle ----------------------------------------------------------------

// One quantity's values as the array sees them. raw and board are read only where present is
// set (and only below sensor_count).
struct SensorArray::QuantityInput {
  std::array<bool, kMaxSensors> present{};
  std::array<Vec3, kMaxSensors> raw;      // as delivered (sensor axes): the stuck test
  std::array<Vec3, kMaxSensors> board;    // board frame (accel: at the origin), before β
  std::array<double, kMaxSensors> var{};  // per-axis variance used by the vote; 0 where absent
  bool learn_allowed = true;              // tracking, after the first warmup samples
  bool learn_blocked = false;             // no learning at all (accel: ω or ω̇ unknown)
};

// The vote's result is its first member, constructed there by the vote (not copied in); the
// combined value is its consensus.
struct SensorArray::QuantityOutput {
  VoteResult vote;
  double var = 0.0;       // reported: consensus variance · noise scale + ambiguity
  double time_var = 0.0;  // gyro: variance of the consensus's sample instant, s²
  bool valid() const { return vote.included_count > 0; }
  const Vec3& value() const { return vote.consensus; }
};

// The figures one quantity's steps share within a cycle.
struct SensorArray::QuantityCycle {
  std::size_t qi = 0;
  const ChannelParams* cp = nullptr;
  std::array<VoteCandidate, kMaxSensors> candidates;  // written for k < n before use
  int n = 1;
  std::uint32_t warmup = 1;  // params' warmup_samples
  bool warm = false;         // still in the warmup: no vote, every present sensor fused
  int present = 0;           // sensors with a sample of this quantity (update_presence)
  double scale = 1.0;        // measured noise scale
  double reject_chi2 = 0.0;  // per-sample threshold, scaled
  double step_chi2 = 0.0;    // bias-step threshold, scaled
  double t_s = 0.0;
  double dt_s = 0.0;
  std::array<bool, kMaxSensors> has_ref{};  // a fused other sensor to compare with
  // Per present sensor only (measure_residuals writes them; no step reads an absent one's).
  std::array<double, kMaxSensors> chi2;     // residual χ² (not divided by the scale)
  std::array<double, kMaxSensors> step;     // bias-step χ² of the residual mean
  std::array<double, kMaxSensors> ref_var;  // per-axis variance of the residual
};

// The samples and the clock of one combine().
struct SensorArray::Cycle {
  std::span<const ImuSample> samples;
  int given = 0;  // samples used: min(size, sensor_count)
  double t_s = 0.0;
  double dt_s = 0.0;  // 0 when there is no usable previous cycle
};

// The accelerometers' values with the centripetal term removed, and the gyro's ω̇.
struct SensorArray::AccelTransport {
  std::array<Vec3, kMaxSensors> z;    // centripetal removed, β not yet (present ones)
  std::array<Vec3, kMaxSensors> pos;  // positions, board frame
  bool alpha_known = false;
  Vec3 alpha_gyro = Vec3::Zero();
  double alpha_var = kUnknownAngularAccelVar;
};

namespace {

// Sample k carries a usable value of q.
bool present(std::span<const ImuSample> samples, int given, int k, Quantity q) {
  if (k >= given) return false;
  const ImuSample& s = samples[uk(k)];
  switch (q) {
    case Quantity::gyro: return s.has_gyro && s.gyro_radps.allFinite();
    case Quantity::accel: return s.has_accel && s.accel_mps2.allFinite();
    case Quantity::mag: return s.has_mag && s.field_uT.allFinite();
  }
  return false;
}

void count_agreement(ChannelHealth& h, double t_s) {
  if (h.consecutive_agreements == 0) h.agree_since_t_s = t_s;
  ++h.consecutive_agreements;
}

// A long run of repeats is stuck only when a working chip would have changed meanwhile: when
// the chips' values change in most samples (noise above the LSB: the others' change rate now,
// else the sensor's own when the run began) ...
constexpr double kNoisyChangeRate = 0.5;
// ... or when the others' mean moved by more than this many LSB during the run (one LSB of
// true change, and the others' own quantisation at both ends).
constexpr double kStuckMotionLsb = 3.0;

// Counts the run of bit-identical raw values and the rate of changes; a new run ends a stuck one.
void track_repeats(ChannelState& c, const Vec3& raw, const ChannelParams& cp, double t_s) {
  const bool same = c.has_last_raw && raw == c.last_raw;
  if (same) {
    ++c.identical_count;
  } else {
    c.identical_count = 1;
    c.identical_since_t_s = t_s;
    c.stuck = false;
  }
  if (c.has_last_raw && cp.stuck_sample_count >= 2) {
    const double gain = 1.0 / static_cast<double>(cp.stuck_sample_count);
    c.change_rate += gain * ((same ? 0.0 : 1.0) - c.change_rate);
  }
  if (!same) c.change_rate_at_run_start = c.change_rate;
  c.last_raw = raw;
  c.has_last_raw = true;
}

// The bias-step mean starts afresh, and with it the variance its excess added.
void restart_step_mean(ChannelState& c) {
  c.step_mean.setZero();
  c.step_excess_var = 0.0;
}

// One step of the chip's output (sensor axes).
double lsb_of(const SensorRange& r, Quantity q) {
  switch (q) {
    case Quantity::gyro: return r.gyro_range_radps / kFullScaleCounts;
    case Quantity::accel: return r.accel_range_mps2 / kFullScaleCounts;
    case Quantity::mag: return r.field_lsb_uT;
  }
  return 0.0;
}

// Long enough a run of repeats to be looked at.
bool long_run(const ChannelState& c, const ChannelParams& cp, double t_s) {
  return cp.stuck_sample_count >= 2 && c.identical_count >= static_cast<std::uint32_t>(cp.stuck_sample_count) &&
         t_s - c.identical_since_t_s >= cp.stuck_min_duration_s;
}

}  // namespace

// ---- Per-quantity processing ----------------------------------------------------------------

SensorArray::SensorArray(const SensorArrayParams& params) : params_(params) {
  params_.sensor_count = std::clamp(params_.sensor_count, 1, kMaxSensors);
  reset();
}

void SensorArray::reset() { state_ = SensorArrayState{}; }

void SensorArray::forget_relative_bias(int sensor, Quantity q) noexcept {
  if (sensor < 0 || sensor >= count()) return;
  ChannelState& c = state_.channel[uk(sensor)][idx(q)];
  c.relative_bias.setZero();
  restart_step_mean(c);
}

SensorArray::QuantityOutput SensorArray::process_quantity(Quantity q, const QuantityInput& in, double t_s,
                                                          double dt_s) noexcept {
  QuantityCycle cy = begin_quantity(q, t_s, dt_s);
  cy.present = update_presence(in, cy);
  const bool any_present = cy.present > 0;
  build_candidates(in, cy);
  QuantityOutput out{vote_quantity(in, cy), 0.0};
  measure_residuals(in, cy, out);
  attribute_bias_step(in, cy, out);
  update_health(in, cy, out);
  // Learning and the noise scale use residuals only: without any (one sensor, or one left)
  // there is nothing to learn from.
  bool any_ref = false;
  for (int k = 0; k < cy.n; ++k) any_ref = any_ref || cy.has_ref[uk(k)];
  if (any_ref) {
    learn_relative_biases(in, cy, out);
    update_noise_scale(cy, out);
  }
  recenter_relative_biases(in, cy);
  // Own history: only a two-way disagreement reads it, and one sensor never has one.
  if (cy.n >= 2) {
    for (int k = 0; k < cy.n; ++k) {
      if (in.present[uk(k)])
        push_history(state_.channel[uk(k)][cy.qi], cy.candidates[uk(k)].value, t_s, params_.max_gap_s);
    }
  }
  if (cy.warm && any_present) end_warmup(cy);
  const VoteResult& result = out.vote;
  if (out.valid()) out.var = result.consensus_var * cy.scale + result.ambiguity_var;
  if (q == Quantity::gyro) out.time_var = consensus_time_var(cy, result);
  return out;
}

double SensorArray::consensus_time_var(const QuantityCycle& cy, const VoteResult& vote) const noexcept {
  // The consensus is the fused sensors' mean weighted by each one's share; their instants
  // independent: Σ share_k²·time_var_k.
  double sum = 0.0;
  for (int k = 0; k < cy.n; ++k) {
    if ((vote.included_mask & (1u << k)) == 0) continue;
    const double share = consensus_share(vote, cy.candidates[uk(k)].var);
    sum += share * share * params_.gyro_time_var_s2[uk(k)];
  }
  return sum;
}

SensorArray::QuantityCycle SensorArray::begin_quantity(Quantity q, double t_s, double dt_s) const noexcept {
  QuantityCycle cy;
  cy.qi = idx(q);
  cy.cp = q == Quantity::gyro ? &params_.gyro : (q == Quantity::accel ? &params_.accel : &params_.mag);
  cy.n = count();
  cy.warmup = static_cast<std::uint32_t>(params_.warmup_samples);
  cy.warm = state_.warmup_cycles[cy.qi] < cy.warmup;
  cy.scale = state_.noise_scale[cy.qi];
  cy.reject_chi2 = cy.cp->reject_chi2 * cy.scale;
  cy.step_chi2 = cy.cp->step_chi2 * cy.scale;
  cy.t_s = t_s;
  cy.dt_s = dt_s;
  return cy;
}

std::span<const VoteCandidate> SensorArray::voters(const QuantityCycle& cy) {
  // The existing sensors only: entries beyond n are never eligible.
  return {cy.candidates.data(), uk(cy.n)};
}

// Presence, dropout, stuck: the checks of a sensor's own samples. Returns how many are present.
int SensorArray::update_presence(const QuantityInput& in, const QuantityCycle& cy) noexcept {
  const ChannelParams& cp = *cy.cp;
  const double t_s = cy.t_s;
  int present_count = 0;
  for (int k = 0; k < cy.n; ++k) {
    if (!in.present[uk(k)]) continue;
    ++present_count;
    track_repeats(state_.channel[uk(k)][cy.qi], in.raw[uk(k)], cp, t_s);
  }
  if (present_count > 0) detect_stuck(in, cy);
  for (int k = 0; k < cy.n; ++k) {
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    ChannelHealth& h = c.health;
    h.fused = false;
    if (!in.present[uk(k)]) {
      if (h.seen && h.state != SensorState::missing && t_s - h.last_sample_t_s >= cp.missing_timeout_s) {
        enter_state(h, SensorState::missing, FaultKind::dropout, t_s);
        h.consecutive_agreements = 0;
      }
      continue;
    }
    if (!h.seen) {
      h.seen = true;
      if (cy.warm)
        enter_state(h, SensorState::ok, FaultKind::none, t_s);
      else
        enter_state(h, SensorState::excluded, FaultKind::learning, t_s);
    } else if (h.state == SensorState::missing) {
      enter_state(h, SensorState::excluded, FaultKind::dropout, t_s);
      h.consecutive_agreements = 0;
    }
    if (c.stuck && !(h.state == SensorState::excluded && h.fault == FaultKind::stuck))
      exclude(h, FaultKind::stuck, t_s);
    h.last_sample_t_s = t_s;
  }
  return present_count;
}

// The coarsest present sensor's output step (sensor axes) of the cycle's quantity.
double SensorArray::coarsest_lsb(const QuantityInput& in, const QuantityCycle& cy) const noexcept {
  double lsb = 0.0;
  for (int k = 0; k < cy.n; ++k) {
    if (in.present[uk(k)]) lsb = std::max(lsb, lsb_of(params_.range[uk(k)], static_cast<Quantity>(cy.qi)));
  }
  return lsb;
}

// Stuck: a long run of bit-identical values that neither quantisation nor stillness explains
// (see kNoisyChangeRate, kStuckMotionLsb). Sensors that all repeat together agree with each
// other: none of them is stuck.
void SensorArray::detect_stuck(const QuantityInput& in, const QuantityCycle& cy) noexcept {
  const ChannelParams& cp = *cy.cp;
  // The others' mean is of their board values before β: the relative biases, still being
  // learned, would move it; a constant offset cancels in its change over the run.
  int present_count = 0, stuck_count = 0;
  for (int k = 0; k < cy.n; ++k) {
    if (!in.present[uk(k)]) continue;
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    Vec3 ref = Vec3::Zero();
    double w_sum = 0.0, rate_sum = 0.0;
    int others = 0;
    std::uint32_t mask = 0;
    for (int j = 0; j < cy.n; ++j) {
      if (j == k || !in.present[uk(j)] || !(in.var[uk(j)] > 0.0)) continue;
      ref += in.board[uk(j)] / in.var[uk(j)];
      w_sum += 1.0 / in.var[uk(j)];
      rate_sum += state_.channel[uk(j)][cy.qi].change_rate;
      mask |= 1u << j;
      ++others;
    }
    if (others > 0) ref /= w_sum;
    // A new run, or other sensors than at its start: the motion is measured from here.
    if (c.identical_count == 1 || mask != c.run_reference_mask) {
      c.run_reference = ref;
      c.run_reference_mask = mask;
    }
    ++present_count;
    if (!c.stuck && long_run(c, cp, cy.t_s)) {
      const double rate = others > 0 ? rate_sum / others : c.change_rate_at_run_start;
      const bool noisy = rate >= kNoisyChangeRate;
      bool others_moved = false;
      if (others > 0) {
        const Vec3 moved = params_.geometry[uk(k)].R_board_from_sensor.transpose() * (ref - c.run_reference);
        others_moved = moved.cwiseAbs().maxCoeff() > kStuckMotionLsb * coarsest_lsb(in, cy);
      }
      c.stuck = noisy || others_moved;
    }
    if (c.stuck) ++stuck_count;
  }
  if (present_count >= 2 && stuck_count == present_count) {
    for (int k = 0; k < cy.n; ++k) state_.channel[uk(k)][cy.qi].stuck = false;
  }
}

// The corrected values of the sensors, and which of them may vote.
void SensorArray::build_candidates(const QuantityInput& in, QuantityCycle& cy) noexcept {
  for (int k = 0; k < cy.n; ++k) {
    const ChannelState& c = state_.channel[uk(k)][cy.qi];
    VoteCandidate& v = cy.candidates[uk(k)];
    v = VoteCandidate{};
    if (!in.present[uk(k)]) continue;
    v.value = in.board[uk(k)] - c.relative_bias;
    const SensorState s = c.health.state;
    v.eligible = !c.stuck && (cy.warm || s == SensorState::ok || s == SensorState::suspect);
    // A fused sensor whose residual mean the noise does not explain weighs as little as it
    // deserves (its excluded peers are judged on their noise alone).
    v.var = in.var[uk(k)] + (v.eligible ? c.step_excess_var : 0.0);
    v.suspect = s == SensorState::suspect && c.health.episode_rejections > 0;
    // Only a two-way disagreement reads it, and one sensor never has one.
    if (cy.n >= 2) v.jump_chi2 = jump_chi2(c, v.value, v.var, cy.t_s);
  }
}

// The vote (none while warming up: every present sensor is fused).
VoteResult SensorArray::vote_quantity(const QuantityInput& in, QuantityCycle& cy) noexcept {
  VoteParams vp{cy.reject_chi2, cy.cp->tolerance, params_.attribution_ratio};
  if (cy.warm) vp.reject_chi2 = kInf;
  VoteResult result = vote(voters(cy), vp);
  if (result.included_count == 0 && !cy.warm && take_back_returning(in, cy)) {
    result = vote(voters(cy), vp);
    readmit_fused(result, cy);
  }
  return result;
}

// Nothing left to fuse: take back sensors excluded only for having been away or new — better
// unverified data than none (a single sensor after a dropout). True when any was taken back.
bool SensorArray::take_back_returning(const QuantityInput& in, QuantityCycle& cy) noexcept {
  bool any = false;
  for (int k = 0; k < cy.n; ++k) {
    const ChannelState& c = state_.channel[uk(k)][cy.qi];
    if (in.present[uk(k)] && !c.stuck && c.health.state == SensorState::excluded &&
        (c.health.fault == FaultKind::dropout || c.health.fault == FaultKind::learning)) {
      cy.candidates[uk(k)].eligible = true;
      any = true;
    }
  }
  return any;
}

// The sensors taken back that the vote fused are ok again.
void SensorArray::readmit_fused(const VoteResult& result, const QuantityCycle& cy) noexcept {
  for (int k = 0; k < cy.n; ++k) {
    if (!fused(result.outcome[uk(k)])) continue;
    ChannelHealth& h = state_.channel[uk(k)][cy.qi].health;
    enter_state(h, SensorState::ok, FaultKind::none, cy.t_s);
    h.episode_rejections = 0;
  }
}

// Residual of sensor k against the fused others; none when no other sensor is fused (always so
// for one sensor), which is what residual_against_others() would answer.
VoteResidual SensorArray::residual_of(int k, QuantityCycle& cy, const QuantityOutput& out) noexcept {
  ChannelState& c = state_.channel[uk(k)][cy.qi];
  VoteResidual r;
  cy.has_ref[uk(k)] =
      (out.vote.included_mask & ~(1u << k)) != 0u && residual_against_others(voters(cy), out.vote, k, r);
  cy.ref_var[uk(k)] = r.var;
  c.health.residual = r.residual;
  cy.chi2[uk(k)] = cy.has_ref[uk(k)] ? r.residual.squaredNorm() / r.var : 0.0;
  return r;
}

// Residuals against the others and the bias-step means.
void SensorArray::measure_residuals(const QuantityInput& in, QuantityCycle& cy, const QuantityOutput& out) noexcept {
  if (cy.present < 2) {
    // No other sensor to compare with: no residual, no step mean (what residual_of() would say).
    for (int k = 0; k < cy.n; ++k) {
      if (!in.present[uk(k)]) continue;
      state_.channel[uk(k)][cy.qi].health.residual.setZero();
      cy.chi2[uk(k)] = cy.step[uk(k)] = cy.ref_var[uk(k)] = 0.0;
    }
    return;
  }
  const double a_step = std::clamp(cy.dt_s / cy.cp->step_time_constant_s, 0.0, 1.0);
  for (int k = 0; k < cy.n; ++k) {
    if (!in.present[uk(k)]) continue;
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    const VoteResidual r = residual_of(k, cy, out);
    cy.step[uk(k)] = 0.0;
    c.step_excess_var = 0.0;
    if (cy.has_ref[uk(k)] && a_step > 0.0) {
      c.step_mean += a_step * (clipped(r.residual, cy.reject_chi2 * r.var) - c.step_mean);
      const double mean_var = r.var * a_step / (2.0 - a_step);  // per axis, the mean's own variance
      cy.step[uk(k)] = c.step_mean.squaredNorm() / mean_var;
      c.step_excess_var = mean_var * std::max(0.0, cy.step[uk(k)] - cy.step_chi2) / 3.0;
    }
  }
}

// Bias-step attribution among the fused: the largest step mean, if it fails.
void SensorArray::attribute_bias_step(const QuantityInput& in, QuantityCycle& cy, QuantityOutput& out) noexcept {
  // A step mean needs a reference: another fused sensor.
  if (cy.warm || out.vote.included_count < 2) return;
  const int worst = largest_failing_step(cy, out);
  if (worst < 0) return;
  int blamed = -1;
  if (out.vote.included_count >= 3)
    blamed = worst;
  else if (out.vote.included_count == 2)
    blamed = blame_one_of_two(cy, out);
  if (blamed >= 0) exclude_for_bias_step(blamed, in, cy, out);
}

bool SensorArray::step_within_limits(const QuantityCycle& cy, int k) const noexcept {
  return cy.step[uk(k)] <= cy.step_chi2 || state_.channel[uk(k)][cy.qi].step_mean.norm() <= cy.cp->tolerance;
}

int SensorArray::largest_failing_step(const QuantityCycle& cy, const QuantityOutput& out) const noexcept {
  int worst = -1;
  for (int k = 0; k < cy.n; ++k) {
    if (!fused(out.vote.outcome[uk(k)]) || !cy.has_ref[uk(k)]) continue;
    if (!step_within_limits(cy, k) && (worst < 0 || cy.step[uk(k)] > cy.step[uk(worst)])) worst = k;
  }
  return worst;
}

// Two fused sensors, one step mean failing: the one with a record of rejections is blamed;
// otherwise both become ambiguous and the output's variance covers either being wrong.
int SensorArray::blame_one_of_two(const QuantityCycle& cy, QuantityOutput& out) const noexcept {
  VoteResult& result = out.vote;
  const auto& cand = cy.candidates;
  const int a = std::countr_zero(result.included_mask);
  const int b = 31 - std::countl_zero(result.included_mask);
  const bool sa = cand[uk(a)].suspect, sb = cand[uk(b)].suspect;
  if (sa != sb) return sa ? a : b;
  result.outcome[uk(a)] = VoteOutcome::ambiguous;
  result.outcome[uk(b)] = VoteOutcome::ambiguous;
  const double wa = cand[uk(b)].var / (cand[uk(a)].var + cand[uk(b)].var);
  const double wb = 1.0 - wa;
  const Vec3& m = state_.channel[uk(a)][cy.qi].step_mean;
  result.ambiguity_var = std::max(result.ambiguity_var, 0.5 * (wa * wa + wb * wb) * m.squaredNorm() / 3.0);
  return -1;
}

void SensorArray::exclude_for_bias_step(int blamed, const QuantityInput& in, QuantityCycle& cy,
                                        QuantityOutput& out) noexcept {
  VoteResult& result = out.vote;
  ChannelState& c = state_.channel[uk(blamed)][cy.qi];
  exclude(c.health, FaultKind::bias_step, cy.t_s);
  result.outcome[uk(blamed)] = VoteOutcome::not_eligible;
  result.included_mask &= ~(1u << blamed);
  result.included_count = mask_count(result.included_mask);
  if (const WeightedMean wm = weighted_mean(voters(cy), result.included_mask); wm.valid) {
    result.consensus = wm.mean;
    result.consensus_var = wm.var;
  }
  // The others' means carry the blamed sensor's share; start them afresh.
  for (int k = 0; k < cy.n; ++k) {
    if (!fused(result.outcome[uk(k)])) continue;
    restart_step_mean(state_.channel[uk(k)][cy.qi]);
    cy.step[uk(k)] = 0.0;
  }
  for (int k = 0; k < cy.n; ++k) {
    if (in.present[uk(k)]) residual_of(k, cy, out);
  }
  cy.step[uk(blamed)] = 0.0;
}

// Health from the vote's outcome: rejections, suspect episodes, agreement runs.
void SensorArray::update_health(const QuantityInput& in, const QuantityCycle& cy, const QuantityOutput& out) noexcept {
  const ChannelParams& cp = *cy.cp;
  const double t_s = cy.t_s;
  for (int k = 0; k < cy.n; ++k) {
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    ChannelHealth& h = c.health;
    const VoteOutcome o = out.vote.outcome[uk(k)];
    // This cycle's share, averaged over kShareAveraging_s; dt 0 (the first cycle, after a gap)
    // takes it as is.
    const double share = in.present[uk(k)] && fused(o) ? consensus_share(out.vote, cy.candidates[uk(k)].var) : 0.0;
    h.fused_share += (cy.dt_s > 0.0 ? std::min(1.0, cy.dt_s / kShareAveraging_s) : 1.0) * (share - h.fused_share);
    if (!in.present[uk(k)]) continue;
    h.fused = fused(o);
    h.residual_chi2 = cy.chi2[uk(k)] / cy.scale;
    h.step_chi2 = cy.step[uk(k)] / cy.scale;
    if (cy.warm) continue;
    const bool agree =
        !c.stuck && (!cy.has_ref[uk(k)] || ((cy.chi2[uk(k)] <= cy.reject_chi2 || h.residual.norm() <= cp.tolerance) &&
                                            step_within_limits(cy, k)));
    switch (o) {
      case VoteOutcome::rejected:
        ++h.rejections;
        ++h.episode_rejections;
        h.consecutive_agreements = 0;
        if (h.state == SensorState::ok) h.episode_rejections = 1;
        if (h.episode_rejections >= static_cast<std::uint32_t>(params_.exclude_after_rejections))
          exclude(h, FaultKind::outlier, t_s);
        else
          enter_state(h, SensorState::suspect, FaultKind::outlier, t_s);
        break;
      case VoteOutcome::ambiguous:
        h.consecutive_agreements = 0;
        if (h.state == SensorState::ok) enter_state(h, SensorState::suspect, FaultKind::disagreement, t_s);
        break;
      case VoteOutcome::included:
        if (agree) {
          count_agreement(h, t_s);
          if (h.state == SensorState::suspect && t_s - h.agree_since_t_s >= params_.suspect_clear_s) {
            enter_state(h, SensorState::ok, FaultKind::none, t_s);
            h.episode_rejections = 0;
          }
        } else {
          h.consecutive_agreements = 0;
        }
        break;
      case VoteOutcome::not_eligible:
        if (h.state == SensorState::excluded) readmit_or_relearn(k, agree, cy);
        break;
    }
  }
}

// An excluded sensor: readmitted after agreeing for recovery_time_s (with nothing fused to compare
// with, its own checks are all the agreement there can be); after relearn_after_s excluded, its
// β is learned afresh.
void SensorArray::readmit_or_relearn(int k, bool agree, const QuantityCycle& cy) noexcept {
  ChannelState& c = state_.channel[uk(k)][cy.qi];
  ChannelHealth& h = c.health;
  const double t_s = cy.t_s;
  if (agree) {
    count_agreement(h, t_s);
    const bool learned = !cy.cp->learn_relative_bias || c.learn_count >= cy.warmup || !cy.has_ref[uk(k)];
    if (learned && t_s - h.agree_since_t_s >= params_.recovery_time_s) {
      enter_state(h, SensorState::ok, FaultKind::none, t_s);
      h.episode_rejections = 0;
      restart_step_mean(c);
      c.relearning = false;
    }
  } else {
    h.consecutive_agreements = 0;
  }
  if (h.state == SensorState::excluded && !c.stuck && !c.relearning && h.fault != FaultKind::learning &&
      params_.relearn_after_s > 0.0 && t_s - h.state_since_t_s >= params_.relearn_after_s) {
    c.relearning = true;
    c.learn_count = 0;
  }
}

// Relative biases. Fused sensors: a projected update that keeps the weighted mean of their β
// (hence the output) where it is; a bias step within the tolerance is drift, and learned so.
// Excluded ones being (re)learned: free.
void SensorArray::learn_relative_biases(const QuantityInput& in, const QuantityCycle& cy,
                                        const QuantityOutput& out) noexcept {
  const ChannelParams& cp = *cy.cp;
  const VoteResult& result = out.vote;
  if (!cp.learn_relative_bias || in.learn_blocked || result.included_count <= 0) return;
  std::array<Vec3, kMaxSensors> delta;  // set below for every k < n
  Vec3 weighted_delta = Vec3::Zero();
  double weight_sum = 0.0;
  const double g_track = std::clamp(cy.dt_s / cp.bias_time_constant_s, 0.0, 1.0);
  for (int k = 0; k < cy.n; ++k) {
    delta[uk(k)].setZero();
    if (!in.present[uk(k)] || !cy.has_ref[uk(k)] || state_.channel[uk(k)][cy.qi].stuck) continue;
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    const VoteOutcome o = result.outcome[uk(k)];
    const bool early = c.learn_count < cy.warmup;
    const Vec3 e = cy.candidates[uk(k)].value - result.consensus;
    const double g = std::max(1.0 / (static_cast<double>(c.learn_count) + 1.0), g_track);
    const double clip = cy.reject_chi2 * cy.ref_var[uk(k)];
    if (fused(o)) {
      const double w = 1.0 / cy.candidates[uk(k)].var;
      weight_sum += w;
      const bool ok_sample =
          cy.warm || (o == VoteOutcome::included && cy.chi2[uk(k)] <= cy.reject_chi2 && step_within_limits(cy, k));
      if (ok_sample && (in.learn_allowed || early)) {
        delta[uk(k)] = g * (early ? e : clipped(e, clip));
        weighted_delta += w * delta[uk(k)];
        ++c.learn_count;
      }
    } else if (c.health.state == SensorState::excluded && (c.relearning || c.health.fault == FaultKind::learning)) {
      c.relative_bias += g * (early ? e : clipped(e, clip));
      ++c.learn_count;
    }
  }
  if (weight_sum > 0.0) {
    const Vec3 mean_delta = weighted_delta / weight_sum;
    for (int k = 0; k < cy.n; ++k) {
      if (fused(result.outcome[uk(k)])) state_.channel[uk(k)][cy.qi].relative_bias += delta[uk(k)] - mean_delta;
    }
  }
}

// Noise scale: how the fused sensors' residuals compare with their noise figures.
void SensorArray::update_noise_scale(const QuantityCycle& cy, const QuantityOutput& out) noexcept {
  if (cy.warm || !(params_.noise_scale_time_constant_s > 0.0) || !(cy.dt_s > 0.0)) return;
  double sum = 0.0;
  int used = 0;
  for (int k = 0; k < cy.n; ++k) {
    if (out.vote.outcome[uk(k)] != VoteOutcome::included || !cy.has_ref[uk(k)]) continue;
    sum += std::min(cy.chi2[uk(k)], cy.reject_chi2) / 3.0;
    ++used;
  }
  if (used < 2) return;
  double& m = state_.noise_scale_mean[cy.qi];
  m += std::clamp(cy.dt_s / params_.noise_scale_time_constant_s, 0.0, 1.0) * (sum / static_cast<double>(used) - m);
  state_.noise_scale[cy.qi] = std::clamp(m, 1.0, params_.max_noise_scale);
}

// Recentre: the weighted mean of the fused set's β drifts back to zero (off by default).
void SensorArray::recenter_relative_biases(const QuantityInput& in, const QuantityCycle& cy) noexcept {
  if (cy.warm || !cy.cp->learn_relative_bias || !(params_.recenter_time_constant_s > 0.0) || !(cy.dt_s > 0.0)) return;
  Vec3 sum = Vec3::Zero();
  double weight_sum = 0.0;
  for (int k = 0; k < cy.n; ++k) {
    const ChannelState& c = state_.channel[uk(k)][cy.qi];
    const SensorState s = c.health.state;
    if (!c.health.seen || (s != SensorState::ok && s != SensorState::suspect)) continue;
    const double w = 1.0 / std::max(in.var[uk(k)], std::numeric_limits<double>::min());
    sum += w * c.relative_bias;
    weight_sum += w;
  }
  if (!(weight_sum > 0.0)) return;
  const Vec3 shift = std::clamp(cy.dt_s / params_.recenter_time_constant_s, 0.0, 1.0) * (sum / weight_sum);
  for (int k = 0; k < cy.n; ++k) state_.channel[uk(k)][cy.qi].relative_bias -= shift;
}

// End of the warmup: sensors that hardly took part go on learning while excluded.
void SensorArray::end_warmup(const QuantityCycle& cy) noexcept {
  ++state_.warmup_cycles[cy.qi];
  if (state_.warmup_cycles[cy.qi] < cy.warmup) return;
  for (int k = 0; k < cy.n; ++k) {
    ChannelState& c = state_.channel[uk(k)][cy.qi];
    if (c.health.seen && c.learn_count < (cy.warmup + 1) / 2 && cy.cp->learn_relative_bias &&
        c.health.state != SensorState::missing && !c.stuck)
      exclude(c.health, FaultKind::learning, cy.t_s);
  }
}

// ---- Angular acceleration from the combined gyro ---------------------------------------------

void SensorArray::update_angular_accel(double t_s, const Vec3& rate_radps, double rate_var) noexcept {
  SensorArrayState& s = state_;
  if (s.rate_history_count > 0) {
    const double dt = t_s - s.rate_history_t_s[uk(s.rate_history_count - 1)];
    if (!(dt > 0.0) || dt > params_.max_gap_s) s.rate_history_count = 0;
  }
  if (s.rate_history_count == 3) {
    s.rate_history[0] = s.rate_history[1];
    s.rate_history[1] = s.rate_history[2];
    s.rate_history_t_s[0] = s.rate_history_t_s[1];
    s.rate_history_t_s[1] = s.rate_history_t_s[2];
    s.rate_history_count = 2;
  }
  const bool had_valid = s.angular_accel_gyro_valid && s.rate_history_count > 0;
  const double dt = s.rate_history_count > 0 ? t_s - s.rate_history_t_s[uk(s.rate_history_count - 1)] : 0.0;
  s.rate_history[uk(s.rate_history_count)] = rate_radps;
  s.rate_history_t_s[uk(s.rate_history_count)] = t_s;
  ++s.rate_history_count;
  const auto cnt = uk(s.rate_history_count);
  const RateDerivative d = backward_derivative(std::span<const Vec3>(s.rate_history.data(), cnt),
                                               std::span<const double>(s.rate_history_t_s.data(), cnt), rate_var);
  if (!d.valid) {
    s.angular_accel_gyro_valid = false;
    s.angular_accel_gyro_radps2.setZero();
    s.angular_accel_gyro_var = 0.0;
    return;
  }
  if (params_.angular_accel_lowpass_hz > 0.0 && had_valid) {
    const double tau = 1.0 / (2.0 * kPi * params_.angular_accel_lowpass_hz);
    const double a = dt / (tau + dt);
    s.angular_accel_gyro_radps2 += a * (d.value - s.angular_accel_gyro_radps2);
    s.angular_accel_gyro_var = d.var * a / (2.0 - a);  // white-noise approximation
  } else {
    s.angular_accel_gyro_radps2 = d.value;
    s.angular_accel_gyro_var = d.var;
  }
  s.angular_accel_gyro_valid = true;
}

// ---- The cycle -------------------------------------------------------------------------------

BoardSample SensorArray::combine(std::span<const ImuSample> samples) noexcept {
  BoardSample out{};
  Cycle cycle;
  cycle.samples = samples;
  cycle.given = static_cast<int>(std::min(samples.size(), static_cast<std::size_t>(count())));
  advance_clock(cycle);
  out.t_s = cycle.t_s;
  bool gyro_valid = false;
  const Vec3 omega = combine_gyro(cycle, out, gyro_valid);
  combine_accel(cycle, omega, gyro_valid, out);
  combine_mag(cycle, out);
  return out;
}

// The cycle's time: the mean t_s of the samples that carry anything (else the latest t_s
// given, else the last cycle's), never before the last cycle; dt 0 across a gap.
void SensorArray::advance_clock(Cycle& cycle) noexcept {
  double t_sum = 0.0, t_latest = -kInf;
  int t_count = 0;
  for (int k = 0; k < cycle.given; ++k) {
    const ImuSample& s = cycle.samples[uk(k)];
    if (!std::isfinite(s.t_s)) continue;
    t_latest = std::max(t_latest, s.t_s);
    if (s.has_gyro || s.has_accel || s.has_mag) {
      t_sum += s.t_s;
      ++t_count;
    }
  }
  double t = t_count > 0 ? t_sum / t_count : t_latest;
  if (!std::isfinite(t)) t = state_.last_t_s;
  double dt = 0.0;
  if (state_.has_time) {
    dt = t - state_.last_t_s;
    if (!(dt > 0.0) || dt > params_.max_gap_s) dt = 0.0;
  }
  if (state_.has_time && t < state_.last_t_s) t = state_.last_t_s;  // never run timers backwards
  state_.last_t_s = t;
  state_.has_time = true;
  ++state_.cycles;
  cycle.t_s = t;
  cycle.dt_s = dt;
}

// Gyro or magnetometer: each sensor's value turned into board axes.
SensorArray::QuantityInput SensorArray::rotated_input(const Cycle& cycle, Quantity q) const noexcept {
  QuantityInput in;
  for (int k = 0; k < count(); ++k) {
    in.present[uk(k)] = present(cycle.samples, cycle.given, k, q);
    if (!in.present[uk(k)]) continue;
    const ImuSample& s = cycle.samples[uk(k)];
    const SensorNoise& noise = params_.noise[uk(k)];
    in.raw[uk(k)] = q == Quantity::gyro ? s.gyro_radps : s.field_uT;
    in.board[uk(k)] = params_.geometry[uk(k)].R_board_from_sensor * in.raw[uk(k)];
    in.var[uk(k)] = q == Quantity::gyro ? noise.gyro_var_radps2 : noise.field_var_uT2;
  }
  return in;
}

// Returns ω for the accelerometers' lever arms: this cycle's, else the last one known, else 0.
Vec3 SensorArray::combine_gyro(const Cycle& cycle, BoardSample& out, bool& valid) noexcept {
  const QuantityInput in = rotated_input(cycle, Quantity::gyro);
  const QuantityOutput res = process_quantity(Quantity::gyro, in, cycle.t_s, cycle.dt_s);
  valid = res.valid();
  if (!res.valid()) return state_.has_last_rate ? state_.last_rate_radps : Vec3::Zero();
  out.has_gyro = true;
  out.gyro_radps = res.value();
  out.gyro_noise_var_radps2 = res.var;
  out.gyro_sensor_mask = res.vote.included_mask;
  out.gyro_time_var_s2 = res.time_var;
  state_.last_rate_radps = res.value();
  state_.has_last_rate = true;
  update_angular_accel(cycle.t_s, res.value(), res.var);
  return res.value();
}

// Magnetometer: a uniform field over the board.
void SensorArray::combine_mag(const Cycle& cycle, BoardSample& out) noexcept {
  const QuantityInput in = rotated_input(cycle, Quantity::mag);
  const QuantityOutput res = process_quantity(Quantity::mag, in, cycle.t_s, cycle.dt_s);
  if (!res.valid()) return;
  out.has_mag = true;
  out.field_uT = res.value();
  out.field_noise_var_uT2 = res.var;
  out.mag_sensor_mask = res.vote.included_mask;
}

// Accelerometer: centripetal removed with ω, tangential with the gyro's ω̇ (for the vote),
// then the chosen solution for the origin.
void SensorArray::combine_accel(const Cycle& cycle, const Vec3& omega, bool gyro_valid, BoardSample& out) noexcept {
  AccelTransport tr;
  tr.alpha_known = state_.angular_accel_gyro_valid;
  tr.alpha_gyro = tr.alpha_known ? state_.angular_accel_gyro_radps2 : Vec3::Zero();
  tr.alpha_var = tr.alpha_known ? state_.angular_accel_gyro_var : kUnknownAngularAccelVar;
  QuantityInput in = accel_input(cycle, omega, tr);
  in.learn_allowed = omega.norm() < params_.accel_bias_max_rate_radps;
  // Without ω̇ the transported values carry α×r_k, a per-sensor pattern that would be
  // learned as relative biases.
  in.learn_blocked = !gyro_valid || !tr.alpha_known;
  const QuantityOutput res = process_quantity(Quantity::accel, in, cycle.t_s, cycle.dt_s);
  if (!res.valid()) return;
  accel_at_origin(tr, res, out);
  out.has_accel = true;
  out.accel_sensor_mask = res.vote.included_mask;
}

SensorArray::QuantityInput SensorArray::accel_input(const Cycle& cycle, const Vec3& omega,
                                                    AccelTransport& tr) const noexcept {
  const int n = count();
  QuantityInput in;
  for (int k = 0; k < n; ++k) {
    in.present[uk(k)] = present(cycle.samples, cycle.given, k, Quantity::accel);
    tr.pos[uk(k)] = params_.geometry[uk(k)].position_m;
  }
  // The present sensors' inverse-variance centroid.
  Vec3 centroid = Vec3::Zero();
  double w_sum = 0.0;
  for (int k = 0; k < n; ++k) {
    if (!in.present[uk(k)]) continue;
    const double w = 1.0 / params_.noise[uk(k)].accel_var_mps2sq;
    centroid += w * tr.pos[uk(k)];
    w_sum += w;
  }
  if (w_sum > 0.0) centroid /= w_sum;
  for (int k = 0; k < n; ++k) {
    if (!in.present[uk(k)]) continue;
    in.raw[uk(k)] = cycle.samples[uk(k)].accel_mps2;
    tr.z[uk(k)] =
        params_.geometry[uk(k)].R_board_from_sensor * in.raw[uk(k)] - centripetal_accel_mps2(omega, tr.pos[uk(k)]);
    in.board[uk(k)] = tr.z[uk(k)] - tr.alpha_gyro.cross(tr.pos[uk(k)]);
    // The vote compares sensors; a common ω̇ error enters their differences through the
    // spread of the positions.
    in.var[uk(k)] =
        params_.noise[uk(k)].accel_var_mps2sq + (2.0 / 3.0) * tr.alpha_var * (tr.pos[uk(k)] - centroid).squaredNorm();
  }
  return in;
}

// The specific force at the origin from the fused accelerometers: the joint (or accelerometer)
// least squares for f and ω̇ with two or more, else the vote's consensus with the gyro's ω̇.
void SensorArray::accel_at_origin(const AccelTransport& tr, const QuantityOutput& res, BoardSample& out) noexcept {
  const int n = count();
  const std::uint32_t mask = res.vote.included_mask;
  const double scale = state_.noise_scale[idx(Quantity::accel)];
  // Variance of the plain combination (noise figures only) and its centroid.
  std::array<Vec3, kMaxSensors> zc;  // written for the fused ones, read only for them
  std::array<double, kMaxSensors> var{};
  for (int k = 0; k < n; ++k) {
    var[uk(k)] = params_.noise[uk(k)].accel_var_mps2sq * scale;
    if ((mask & (1u << k)) == 0u) continue;
    zc[uk(k)] = tr.z[uk(k)] - state_.channel[uk(k)][idx(Quantity::accel)].relative_bias;
  }
  // One accelerometer cannot see ω̇: the joint solve needs two or more.
  if (params_.angular_accel_method != AngularAccelMethod::gyro_derivative && mask_count(mask) >= 2) {
    const double prior_var = params_.angular_accel_method == AngularAccelMethod::joint
                                 ? tr.alpha_var + params_.angular_accel_model_var_radps2sq
                                 : 1e6 * (tr.alpha_var + params_.angular_accel_model_var_radps2sq);
    const OriginForceSolution sol = solve_origin_specific_force(
        std::span<const Vec3>(zc.data(), uk(n)), std::span<const Vec3>(tr.pos.data(), uk(n)),
        std::span<const double>(var.data(), uk(n)), mask, tr.alpha_gyro, prior_var);
    if (sol.valid) {
      out.accel_mps2 = sol.specific_force_mps2;
      out.accel_noise_var_mps2sq = sol.specific_force_cov.trace() / 3.0 + res.vote.ambiguity_var;
      state_.angular_accel_radps2 = sol.angular_accel_radps2;
      return;
    }
  }
  double info = 0.0;
  Vec3 r_bar = Vec3::Zero();
  for (int k = 0; k < n; ++k) {
    if ((mask & (1u << k)) == 0u) continue;
    info += 1.0 / var[uk(k)];
    r_bar += tr.pos[uk(k)] / var[uk(k)];
  }
  r_bar /= info;
  out.accel_mps2 = res.value();
  out.accel_noise_var_mps2sq = 1.0 / info + (2.0 / 3.0) * tr.alpha_var * r_bar.squaredNorm() + res.vote.ambiguity_var;
  state_.angular_accel_radps2 = tr.alpha_gyro;
}

// ---- Queries ---------------------------------------------------------------------------------

SensorHealth SensorArray::health(int sensor) const {
  SensorHealth out;
  if (sensor < 0 || sensor >= count()) return out;
  for (int q = 0; q < kQuantityCount; ++q) out.channel[uk(q)] = state_.channel[uk(sensor)][uk(q)].health;
  const ChannelHealth& mag = out.channel[idx(Quantity::mag)];
  auto down = [](const ChannelHealth& h) {
    return h.state == SensorState::excluded || h.state == SensorState::missing;
  };
  // The gyro and the accelerometer decide; a sensor without either is judged by its magnetometer.
  bool any_primary = false, all_primary_missing = true, primary_down = false, suspect = false;
  for (const Quantity q : {Quantity::gyro, Quantity::accel}) {
    const ChannelHealth& h = out.channel[idx(q)];
    if (!h.seen) continue;
    any_primary = true;
    if (h.state != SensorState::missing) all_primary_missing = false;
    if (down(h)) primary_down = true;
    if (h.state == SensorState::suspect) suspect = true;
  }
  if (!any_primary) {
    out.state = mag.seen ? mag.state : SensorState::missing;
    return out;
  }
  if (mag.seen && (mag.state == SensorState::suspect || down(mag))) suspect = true;
  if (all_primary_missing)
    out.state = SensorState::missing;
  else if (primary_down)
    out.state = SensorState::excluded;
  else if (suspect)
    out.state = SensorState::suspect;
  else
    out.state = SensorState::ok;
  return out;
}

Vec3 SensorArray::relative_bias_board(int sensor, Quantity q) const {
  if (sensor < 0 || sensor >= count()) return Vec3::Zero();
  return state_.channel[uk(sensor)][idx(q)].relative_bias;
}

Vec3 SensorArray::gyro_bias_sensor_radps(int sensor, const Vec3& common_bias_board_radps) const {
  if (sensor < 0 || sensor >= count()) return Vec3::Zero();
  return params_.geometry[uk(sensor)].R_board_from_sensor.transpose() *
         (common_bias_board_radps + relative_bias_board(sensor, Quantity::gyro));
}

}  // namespace imu::fusion
