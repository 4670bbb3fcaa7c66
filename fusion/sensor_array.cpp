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
  if (c.history_count > 0 && !(t_s - c.history_t_s[uk(c.history_count - 1)] <= max_gap_s &&
                               t_s > c.history_t_s[uk(c.history_count - 1)])) {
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
    if (!g.position_m.allFinite() || !g.R_board_from_sensor.allFinite())
      return "sensor geometry must be finite";
    const Mat3& R = g.R_board_from_sensor;
    if ((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0.0)
      return "R_board_from_sensor must be a rotation";
    const SensorNoise& n = p.noise[uk(k)];
    if (!finite_positive(n.gyro_var_radps2) || !finite_positive(n.accel_var_mps2sq) ||
        !finite_positive(n.field_var_uT2))
      return "noise variances must be positive and finite";
  }
  for (const ChannelParams* c : {&p.gyro, &p.accel, &p.mag}) {
    if (!finite_positive(c->reject_chi2) || !finite_positive(c->step_chi2))
      return "reject_chi2 and step_chi2 must be positive";
    if (!(c->min_residual >= 0.0)) return "min_residual must be >= 0";
    if (!finite_positive(c->step_time_constant_s) || !finite_positive(c->missing_timeout_s) ||
        !finite_positive(c->bias_time_constant_s))
      return "time constants and timeouts must be positive";
    if (!(c->stuck_min_duration_s >= 0.0)) return "stuck_min_duration_s must be >= 0";
  }
  if (p.warmup_samples < 1) return "warmup_samples must be >= 1";
  if (p.exclude_after_rejections < 1) return "exclude_after_rejections must be >= 1";
  if (!(p.suspect_clear_s >= 0.0) || !(p.readmit_s >= 0.0)) return "suspect/readmit times must be >= 0";
  if (!finite_positive(p.max_gap_s)) return "max_gap_s must be positive";
  if (!(p.angular_accel_lowpass_hz >= 0.0) || !(p.angular_accel_model_var_radps2sq >= 0.0))
    return "angular-acceleration settings must be >= 0";
  if (!(p.attribution_ratio >= 1.0)) return "attribution_ratio must be >= 1";
  if (!(p.max_noise_scale >= 1.0)) return "max_noise_scale must be >= 1";
  if (!(p.accel_bias_max_rate_radps >= 0.0)) return "accel_bias_max_rate_radps must be >= 0";
  return nullptr;
}

// ---- Per-quantity processing ----------------------------------------------------------------

SensorArray::SensorArray(const SensorArrayParams& params) : params_(params) {
  params_.sensor_count = std::clamp(params_.sensor_count, 1, kMaxSensors);
  reset();
}

void SensorArray::reset() { state_ = SensorArrayState{}; }

void SensorArray::process_quantity(Quantity q, const QuantityInput& in, double t_s, double dt_s,
                                   QuantityOutput& out) noexcept {
  const ChannelParams& cp =
      q == Quantity::gyro ? params_.gyro : (q == Quantity::accel ? params_.accel : params_.mag);
  const std::size_t qi = idx(q);
  const int n = count();
  // The vote and the residuals look at the existing sensors only (entries beyond n are never
  // eligible, so the result is the same; scanning them cost more than the one sensor itself).
  const std::span<const VoteCandidate> voters(out.candidates.data(), uk(n));
  const bool warm = state_.warmup_cycles[qi] < static_cast<std::uint32_t>(params_.warmup_samples);
  const double scale = state_.noise_scale[qi];
  const double reject_chi2 = cp.reject_chi2 * scale;
  const double step_chi2 = cp.step_chi2 * scale;
  const auto warmup = static_cast<std::uint32_t>(params_.warmup_samples);
  bool any_present = false;

  // 1. Presence, dropout, stuck.
  for (int k = 0; k < n; ++k) {
    ChannelState& c = state_.channel[uk(k)][qi];
    ChannelHealth& h = c.health;
    h.fused = false;
    if (!in.present[uk(k)]) {
      if (h.seen && h.state != SensorState::missing && t_s - h.last_sample_t_s >= cp.missing_timeout_s) {
        enter_state(h, SensorState::missing, FaultKind::dropout, t_s);
        h.consecutive_agreements = 0;
      }
      continue;
    }
    any_present = true;
    if (c.has_last_raw && in.raw[uk(k)] == c.last_raw) {
      ++c.identical_count;
    } else {
      c.identical_count = 1;
      c.identical_since_t_s = t_s;
    }
    c.last_raw = in.raw[uk(k)];
    c.has_last_raw = true;
    c.stuck = cp.stuck_samples >= 2 && c.identical_count >= static_cast<std::uint32_t>(cp.stuck_samples) &&
              t_s - c.identical_since_t_s >= cp.stuck_min_duration_s;
    if (!h.seen) {
      h.seen = true;
      if (warm) enter_state(h, SensorState::ok, FaultKind::none, t_s);
      else enter_state(h, SensorState::excluded, FaultKind::learning, t_s);
    } else if (h.state == SensorState::missing) {
      enter_state(h, SensorState::excluded, FaultKind::dropout, t_s);
      h.consecutive_agreements = 0;
    }
    if (c.stuck && !(h.state == SensorState::excluded && h.fault == FaultKind::stuck))
      exclude(h, FaultKind::stuck, t_s);
    h.last_sample_t_s = t_s;
  }

  // A lone sensor in its steady state takes the short way (same result, a third of the work).
  if (n == 1 && !warm && in.present[0] && params_.recenter_time_constant_s <= 0.0 &&
      lone_sensor_steady_state(qi, in, t_s, scale, out))
    return;

  // 2. Candidates: the corrected values of the sensors allowed to vote.
  auto& cand = out.candidates;
  for (int k = 0; k < n; ++k) {
    const ChannelState& c = state_.channel[uk(k)][qi];
    VoteCandidate& v = cand[uk(k)];
    v = VoteCandidate{};
    if (!in.present[uk(k)]) continue;
    v.value = in.board[uk(k)] - c.relative_bias;
    v.var = in.var[uk(k)];
    const SensorState s = c.health.state;
    v.eligible = !c.stuck && (warm || s == SensorState::ok || s == SensorState::suspect);
    v.suspect = s == SensorState::suspect && c.health.episode_rejections > 0;
    // Only a two-way disagreement reads it, and one sensor never has one.
    if (n >= 2) v.jump_chi2 = jump_chi2(c, v.value, v.var, t_s);
  }

  // 3. The vote (none while warming up: every present sensor is fused).
  VoteParams vp{reject_chi2, cp.min_residual, params_.attribution_ratio};
  if (warm) vp.reject_chi2 = kInf;
  VoteResult& result = out.vote;
  result = vote(voters, vp);

  // 4. Nothing left to fuse: take back sensors excluded only for having been away or new —
  //    better unverified data than none (a single sensor after a dropout).
  if (result.included_count == 0 && !warm) {
    bool any = false;
    for (int k = 0; k < n; ++k) {
      const ChannelState& c = state_.channel[uk(k)][qi];
      if (in.present[uk(k)] && !c.stuck && c.health.state == SensorState::excluded &&
          (c.health.fault == FaultKind::dropout || c.health.fault == FaultKind::learning)) {
        cand[uk(k)].eligible = true;
        any = true;
      }
    }
    if (any) {
      result = vote(voters, vp);
      for (int k = 0; k < n; ++k) {
        if (!fused(result.outcome[uk(k)])) continue;
        ChannelHealth& h = state_.channel[uk(k)][qi].health;
        enter_state(h, SensorState::ok, FaultKind::none, t_s);
        h.episode_rejections = 0;
      }
    }
  }

  // 5. Residuals against the others and the bias-step means.
  const double a_step = std::clamp(dt_s / cp.step_time_constant_s, 0.0, 1.0);
  std::array<bool, kMaxSensors> has_ref{};
  std::array<double, kMaxSensors> chi2{};
  std::array<double, kMaxSensors> step{};
  std::array<double, kMaxSensors> ref_var{};
  auto residuals = [&](int k) {
    ChannelState& c = state_.channel[uk(k)][qi];
    VoteResidual r;
    // No other sensor fused (always so for one sensor): nothing to compare with, which is what
    // residual_against_others() would answer (false, zero residual and variance).
    has_ref[uk(k)] = (result.included_mask & ~(1u << k)) != 0u &&
                     residual_against_others(voters, result, k, r);
    ref_var[uk(k)] = r.var;
    c.health.residual = r.residual;
    chi2[uk(k)] = has_ref[uk(k)] ? r.residual.squaredNorm() / r.var : 0.0;
    return r;
  };
  for (int k = 0; k < n; ++k) {
    if (!in.present[uk(k)]) continue;
    ChannelState& c = state_.channel[uk(k)][qi];
    const VoteResidual r = residuals(k);
    step[uk(k)] = 0.0;
    if (has_ref[uk(k)] && a_step > 0.0) {
      c.step_mean += a_step * (clipped(r.residual, reject_chi2 * r.var) - c.step_mean);
      step[uk(k)] = c.step_mean.squaredNorm() / (r.var * a_step / (2.0 - a_step));
    }
  }

  // 6. Bias-step attribution among the fused: the largest step mean, if it fails.
  if (!warm) {
    int worst = -1;
    for (int k = 0; k < n; ++k) {
      if (!fused(result.outcome[uk(k)]) || !has_ref[uk(k)]) continue;
      const ChannelState& c = state_.channel[uk(k)][qi];
      if (step[uk(k)] > step_chi2 && c.step_mean.norm() > cp.min_residual &&
          (worst < 0 || step[uk(k)] > step[uk(worst)]))
        worst = k;
    }
    if (worst >= 0) {
      int blamed = -1;
      if (result.included_count >= 3) {
        blamed = worst;
      } else if (result.included_count == 2) {
        const int a = std::countr_zero(result.included_mask);
        const int b = 31 - std::countl_zero(result.included_mask);
        const bool sa = cand[uk(a)].suspect, sb = cand[uk(b)].suspect;
        if (sa != sb) {
          blamed = sa ? a : b;
        } else {
          result.outcome[uk(a)] = VoteOutcome::ambiguous;
          result.outcome[uk(b)] = VoteOutcome::ambiguous;
          const double wa = cand[uk(b)].var / (cand[uk(a)].var + cand[uk(b)].var);
          const double wb = 1.0 - wa;
          const Vec3& m = state_.channel[uk(a)][qi].step_mean;
          result.ambiguity_var =
              std::max(result.ambiguity_var, 0.5 * (wa * wa + wb * wb) * m.squaredNorm() / 3.0);
        }
      }
      if (blamed >= 0) {
        ChannelState& c = state_.channel[uk(blamed)][qi];
        exclude(c.health, FaultKind::bias_step, t_s);
        result.outcome[uk(blamed)] = VoteOutcome::not_eligible;
        result.included_mask &= ~(1u << blamed);
        result.included_count = mask_count(result.included_mask);
        WeightedMean wm;
        if (weighted_mean(voters, result.included_mask, wm)) {
          result.consensus = wm.mean;
          result.consensus_var = wm.var;
        }
        // The others' means carry the blamed sensor's share; start them afresh.
        for (int k = 0; k < n; ++k) {
          if (!fused(result.outcome[uk(k)])) continue;
          state_.channel[uk(k)][qi].step_mean.setZero();
          step[uk(k)] = 0.0;
        }
        for (int k = 0; k < n; ++k) {
          if (in.present[uk(k)]) residuals(k);
        }
        step[uk(blamed)] = 0.0;
      }
    }
  }

  // 7. Health.
  for (int k = 0; k < n; ++k) {
    if (!in.present[uk(k)]) continue;
    ChannelState& c = state_.channel[uk(k)][qi];
    ChannelHealth& h = c.health;
    const VoteOutcome o = result.outcome[uk(k)];
    h.fused = fused(o);
    h.residual_chi2 = chi2[uk(k)] / scale;
    h.step_chi2 = step[uk(k)] / scale;
    if (warm) continue;
    const bool agree =
        !c.stuck && (!has_ref[uk(k)] ||
                     ((chi2[uk(k)] <= reject_chi2 || h.residual.norm() <= cp.min_residual) &&
                      (step[uk(k)] <= step_chi2 || c.step_mean.norm() <= cp.min_residual)));
    auto count_agreement = [&] {
      if (h.consecutive_agreements == 0) h.agree_since_t_s = t_s;
      ++h.consecutive_agreements;
    };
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
          count_agreement();
          if (h.state == SensorState::suspect && t_s - h.agree_since_t_s >= params_.suspect_clear_s) {
            enter_state(h, SensorState::ok, FaultKind::none, t_s);
            h.episode_rejections = 0;
          }
        } else {
          h.consecutive_agreements = 0;
        }
        break;
      case VoteOutcome::not_eligible:
        if (h.state != SensorState::excluded) break;
        // With nothing fused to compare with (a lone sensor), its own checks (not stuck) are
        // all the agreement there can be.
        if (agree) {
          count_agreement();
          const bool learned = !cp.learn_relative_bias || c.learn_count >= warmup || !has_ref[uk(k)];
          if (learned && t_s - h.agree_since_t_s >= params_.readmit_s) {
            enter_state(h, SensorState::ok, FaultKind::none, t_s);
            h.episode_rejections = 0;
            c.step_mean.setZero();
            c.relearning = false;
          }
        } else {
          h.consecutive_agreements = 0;
        }
        if (h.state == SensorState::excluded && !c.stuck && !c.relearning &&
            h.fault != FaultKind::learning && params_.relearn_after_s > 0.0 &&
            t_s - h.state_since_t_s >= params_.relearn_after_s) {
          c.relearning = true;
          c.learn_count = 0;
        }
        break;
    }
  }

  // Steps 8 and 9 learn from residuals only: without any (one sensor, or one left) they do nothing.
  bool any_ref = false;
  for (int k = 0; k < n; ++k) any_ref = any_ref || has_ref[uk(k)];

  // 8. Relative biases. Fused sensors: a projected update that keeps the weighted mean of
  //    their β (hence the output) where it is. Excluded ones being (re)learned: free.
  if (any_ref && cp.learn_relative_bias && !in.learn_blocked && result.included_count > 0) {
    std::array<Vec3, kMaxSensors> delta;  // set below for every k < n
    Vec3 weighted_delta = Vec3::Zero();
    double weight_sum = 0.0;
    const double g_track = std::clamp(dt_s / cp.bias_time_constant_s, 0.0, 1.0);
    for (int k = 0; k < n; ++k) {
      delta[uk(k)].setZero();
      if (!in.present[uk(k)] || !has_ref[uk(k)] || state_.channel[uk(k)][qi].stuck) continue;
      ChannelState& c = state_.channel[uk(k)][qi];
      const VoteOutcome o = result.outcome[uk(k)];
      const bool early = c.learn_count < warmup;
      const Vec3 e = cand[uk(k)].value - result.consensus;
      const double g = std::max(1.0 / (static_cast<double>(c.learn_count) + 1.0), g_track);
      if (fused(o)) {
        const double w = 1.0 / cand[uk(k)].var;
        weight_sum += w;
        const bool ok_sample = warm || (o == VoteOutcome::included && chi2[uk(k)] <= reject_chi2 &&
                                        step[uk(k)] <= step_chi2);
        if (ok_sample && (in.learn_allowed || early)) {
          delta[uk(k)] = g * (early ? e : clipped(e, reject_chi2 * ref_var[uk(k)]));
          weighted_delta += w * delta[uk(k)];
          ++c.learn_count;
        }
      } else if (c.health.state == SensorState::excluded &&
                 (c.relearning || c.health.fault == FaultKind::learning)) {
        c.relative_bias += g * (early ? e : clipped(e, reject_chi2 * ref_var[uk(k)]));
        ++c.learn_count;
      }
    }
    if (weight_sum > 0.0) {
      const Vec3 mean_delta = weighted_delta / weight_sum;
      for (int k = 0; k < n; ++k) {
        if (fused(result.outcome[uk(k)]))
          state_.channel[uk(k)][qi].relative_bias += delta[uk(k)] - mean_delta;
      }
    }
  }

  // 9. Noise scale: how the fused sensors' residuals compare with their noise figures.
  if (any_ref && !warm && params_.noise_scale_time_constant_s > 0.0 && dt_s > 0.0) {
    double sum = 0.0;
    int used = 0;
    for (int k = 0; k < n; ++k) {
      if (result.outcome[uk(k)] != VoteOutcome::included || !has_ref[uk(k)]) continue;
      sum += std::min(chi2[uk(k)], reject_chi2) / 3.0;
      ++used;
    }
    if (used >= 2) {
      double& m = state_.noise_scale_mean[qi];
      m += std::clamp(dt_s / params_.noise_scale_time_constant_s, 0.0, 1.0) *
           (sum / static_cast<double>(used) - m);
      state_.noise_scale[qi] = std::clamp(m, 1.0, params_.max_noise_scale);
    }
  }

  // 10. Recentre: the weighted mean of the fused set's β drifts back to zero.
  if (!warm && cp.learn_relative_bias && params_.recenter_time_constant_s > 0.0 && dt_s > 0.0) {
    Vec3 sum = Vec3::Zero();
    double weight_sum = 0.0;
    for (int k = 0; k < n; ++k) {
      const ChannelState& c = state_.channel[uk(k)][qi];
      const SensorState s = c.health.state;
      if (!c.health.seen || (s != SensorState::ok && s != SensorState::suspect)) continue;
      const double w = 1.0 / std::max(in.var[uk(k)], std::numeric_limits<double>::min());
      sum += w * c.relative_bias;
      weight_sum += w;
    }
    if (weight_sum > 0.0) {
      const Vec3 shift =
          std::clamp(dt_s / params_.recenter_time_constant_s, 0.0, 1.0) * (sum / weight_sum);
      for (int k = 0; k < n; ++k) state_.channel[uk(k)][qi].relative_bias -= shift;
    }
  }

  // 11. Own history (two-sensor attribution).
  for (int k = 0; k < n; ++k) {
    if (in.present[uk(k)]) push_history(state_.channel[uk(k)][qi], cand[uk(k)].value, t_s, params_.max_gap_s);
  }

  // 12. End of the warmup: sensors that hardly took part go on learning while excluded.
  if (warm && any_present) {
    ++state_.warmup_cycles[qi];
    if (state_.warmup_cycles[qi] >= warmup) {
      for (int k = 0; k < n; ++k) {
        ChannelState& c = state_.channel[uk(k)][qi];
        if (c.health.seen && c.learn_count < (warmup + 1) / 2 && cp.learn_relative_bias &&
            c.health.state != SensorState::missing && !c.stuck)
          exclude(c.health, FaultKind::learning, t_s);
      }
    }
  }

  // 13. Output.
  out.valid = result.included_count > 0;
  if (out.valid) {
    out.value = result.consensus;
    out.var = result.consensus_var * scale + result.ambiguity_var;
  }
}

// The steps 2-13 above for the case that dominates a one-sensor board: one sensor, present,
// not stuck, ok, after the warmup, no recentring. Nothing to vote with, so its value is the
// output: the vote includes it (when usable), it has no residual (so no bias-step test and
// nothing to learn from in steps 8 and 9), it counts one more agreement. Every expression
// that reaches the state or the output is the one the general path evaluates, so the result
// is bit for bit the same. Anything else (unusable value, suspect/excluded/missing, warmup)
// returns false before touching the state, and the general path runs.
bool SensorArray::lone_sensor_steady_state(std::size_t qi, const QuantityInput& in, double t_s,
                                           double scale, QuantityOutput& out) noexcept {
  ChannelState& c = state_.channel[0][qi];
  ChannelHealth& h = c.health;
  if (c.stuck || h.state != SensorState::ok) return false;
  VoteCandidate& v = out.candidates[0];
  v = VoteCandidate{};
  v.value = in.board[0] - c.relative_bias;
  v.var = in.var[0];
  v.eligible = true;  // not stuck and ok; not suspect; jump_chi2 unknown (read by two only)
  if (!(v.var > 0.0) || !std::isfinite(v.var) || !v.value.allFinite()) return false;  // vote's usable()

  // 3. The vote of one usable candidate: its weighted mean is its value and variance, exactly
  //    (weighted_mean's one-candidate case; calling it cost a store-forwarding stall a quantity).
  VoteResult& result = out.vote;
  result = VoteResult{};
  result.outcome[0] = VoteOutcome::included;
  result.consensus = v.value;
  result.consensus_var = v.var;
  result.included_mask = 1u;
  result.included_count = 1;

  // 5. No other sensor: no residual, no bias-step mean.
  h.residual = Vec3::Zero();
  // 7. Health: fused, agrees (not stuck, nothing to disagree with), stays ok.
  h.fused = true;
  h.residual_chi2 = 0.0 / scale;
  h.step_chi2 = 0.0 / scale;
  if (h.consecutive_agreements == 0) h.agree_since_t_s = t_s;
  ++h.consecutive_agreements;
  // 8-10: nothing to learn from, no noise scale with one sensor, recentring is off.
  // 11. Own history.
  push_history(c, v.value, t_s, params_.max_gap_s);
  // 13. Output.
  out.valid = true;
  out.value = result.consensus;
  out.var = result.consensus_var * scale + result.ambiguity_var;
  return true;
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
                                               std::span<const double>(s.rate_history_t_s.data(), cnt),
                                               rate_var);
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

void SensorArray::combine(std::span<const ImuSample> samples, BoardSample& out) noexcept {
  const int n = count();
  const auto given = static_cast<int>(std::min(samples.size(), static_cast<std::size_t>(n)));
  out = BoardSample{};

  // Cycle time.
  double t_sum = 0.0, t_latest = -kInf;
  int t_count = 0;
  for (int k = 0; k < given; ++k) {
    const ImuSample& s = samples[uk(k)];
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
  out.t_s = t;

  auto present = [&](int k, Quantity q) {
    if (k >= given) return false;
    const ImuSample& s = samples[uk(k)];
    switch (q) {
      case Quantity::gyro: return s.has_gyro && s.gyro_radps.allFinite();
      case Quantity::accel: return s.has_accel && s.accel_mps2.allFinite();
      case Quantity::mag: return s.has_mag && s.field_uT.allFinite();
    }
    return false;
  };

  // ---- Gyro.
  QuantityInput& in = scratch_input_;
  QuantityOutput& res = scratch_output_;
  in.clear();
  for (int k = 0; k < n; ++k) {
    in.present[uk(k)] = present(k, Quantity::gyro);
    if (!in.present[uk(k)]) continue;
    in.raw[uk(k)] = samples[uk(k)].gyro_radps;
    in.board[uk(k)] = params_.geometry[uk(k)].R_board_from_sensor * in.raw[uk(k)];
    in.var[uk(k)] = params_.noise[uk(k)].gyro_var_radps2;
  }
  process_quantity(Quantity::gyro, in, t, dt, res);
  Vec3 omega = state_.has_last_rate ? state_.last_rate_radps : Vec3::Zero();
  if (res.valid) {
    out.has_gyro = true;
    out.gyro_radps = res.value;
    out.gyro_noise_var_radps2 = res.var;
    out.gyro_sensor_mask = res.vote.included_mask;
    omega = res.value;
    state_.last_rate_radps = omega;
    state_.has_last_rate = true;
    update_angular_accel(t, omega, res.var);
  }

  // ---- Accelerometer: centripetal removed with ω, tangential with the gyro's ω̇ (for the
  //      vote), then the chosen solution for the origin.
  const bool alpha_known = state_.angular_accel_gyro_valid;
  const Vec3 alpha_gyro = alpha_known ? state_.angular_accel_gyro_radps2 : Vec3::Zero();
  const double alpha_var = alpha_known ? state_.angular_accel_gyro_var : kUnknownAngularAccelVar;
  // Per sensor, written for k < n where read (z: present ones; zc: fused ones), so not zeroed.
  std::array<Vec3, kMaxSensors> z;  // centripetal removed, β not yet
  std::array<Vec3, kMaxSensors> pos;
  in.clear();
  std::uint32_t accel_present = 0;
  for (int k = 0; k < n; ++k) {
    in.present[uk(k)] = present(k, Quantity::accel);
    pos[uk(k)] = params_.geometry[uk(k)].position_m;
    if (in.present[uk(k)]) accel_present |= 1u << k;
  }
  // The present sensors' weighted centroid depends on the params and on which sensors are
  // present only: computed again when that set changes, not every cycle.
  AccelGeometryCache& geo = accel_geometry_;
  if (!geo.centroid_valid || geo.present_mask != accel_present) {
    Vec3 centroid = Vec3::Zero();
    double w_sum = 0.0;
    for (int k = 0; k < n; ++k) {
      if (!in.present[uk(k)]) continue;
      const double w = 1.0 / params_.noise[uk(k)].accel_var_mps2sq;
      centroid += w * pos[uk(k)];
      w_sum += w;
    }
    if (w_sum > 0.0) centroid /= w_sum;
    geo.centroid = centroid;
    geo.present_mask = accel_present;
    geo.centroid_valid = true;
  }
  const Vec3& centroid = geo.centroid;
  for (int k = 0; k < n; ++k) {
    if (!in.present[uk(k)]) continue;
    in.raw[uk(k)] = samples[uk(k)].accel_mps2;
    z[uk(k)] = params_.geometry[uk(k)].R_board_from_sensor * in.raw[uk(k)] -
               centripetal_accel_mps2(omega, pos[uk(k)]);
    in.board[uk(k)] = z[uk(k)] - alpha_gyro.cross(pos[uk(k)]);
    // The vote compares sensors; a common ω̇ error enters their differences through the
    // spread of the positions.
    in.var[uk(k)] = params_.noise[uk(k)].accel_var_mps2sq +
                    (2.0 / 3.0) * alpha_var * (pos[uk(k)] - centroid).squaredNorm();
  }
  in.learn_allowed = omega.norm() < params_.accel_bias_max_rate_radps;
  // Without ω̇ the transported values carry α×r_k, a per-sensor pattern that would be
  // learned as relative biases.
  in.learn_blocked = !res.valid || !alpha_known;
  process_quantity(Quantity::accel, in, t, dt, res);
  if (res.valid) {
    const std::uint32_t mask = res.vote.included_mask;
    const double scale = state_.noise_scale[idx(Quantity::accel)];
    // Variance of the plain combination (noise figures only) and its centroid.
    std::array<Vec3, kMaxSensors> zc;
    std::array<double, kMaxSensors> var{};
    for (int k = 0; k < n; ++k) {
      var[uk(k)] = params_.noise[uk(k)].accel_var_mps2sq * scale;
      if ((mask & (1u << k)) == 0u) continue;
      zc[uk(k)] = z[uk(k)] - state_.channel[uk(k)][idx(Quantity::accel)].relative_bias;
    }
    // Depends on the fused set and the noise scale only (the scale is fixed with one sensor).
    if (!geo.fused_valid || geo.fused_mask != mask || geo.fused_scale != scale) {
      double info = 0.0;
      Vec3 r_bar = Vec3::Zero();
      for (int k = 0; k < n; ++k) {
        if ((mask & (1u << k)) == 0u) continue;
        info += 1.0 / var[uk(k)];
        r_bar += pos[uk(k)] / var[uk(k)];
      }
      r_bar /= info;
      geo.info = info;
      geo.r_bar = r_bar;
      geo.fused_mask = mask;
      geo.fused_scale = scale;
      geo.fused_valid = true;
    }
    const double info = geo.info;
    const Vec3& r_bar = geo.r_bar;
    bool solved = false;
    // One accelerometer cannot see ω̇ (the 6x6 solve would return the gyro prior at ~1 µs a
    // cycle): the joint solve needs two or more.
    if (params_.angular_accel_method != AngularAccelMethod::gyro_derivative && mask_count(mask) >= 2) {
      const double prior_var = params_.angular_accel_method == AngularAccelMethod::joint
                                   ? alpha_var + params_.angular_accel_model_var_radps2sq
                                   : 1e6 * (alpha_var + params_.angular_accel_model_var_radps2sq);
      const OriginForceSolution sol = solve_origin_specific_force(
          std::span<const Vec3>(zc.data(), uk(n)), std::span<const Vec3>(pos.data(), uk(n)),
          std::span<const double>(var.data(), uk(n)), mask, alpha_gyro, prior_var);
      if (sol.valid) {
        out.accel_mps2 = sol.specific_force_mps2;
        out.accel_noise_var_mps2sq = sol.specific_force_cov.trace() / 3.0 + res.vote.ambiguity_var;
        state_.angular_accel_radps2 = sol.angular_accel_radps2;
        solved = true;
      }
    }
    if (!solved) {
      out.accel_mps2 = res.value;
      out.accel_noise_var_mps2sq =
          1.0 / info + (2.0 / 3.0) * alpha_var * r_bar.squaredNorm() + res.vote.ambiguity_var;
      state_.angular_accel_radps2 = alpha_gyro;
    }
    out.has_accel = true;
    out.accel_sensor_mask = mask;
  }

  // ---- Magnetometer: a uniform field over the board.
  in.clear();
  for (int k = 0; k < n; ++k) {
    in.present[uk(k)] = present(k, Quantity::mag);
    if (!in.present[uk(k)]) continue;
    in.raw[uk(k)] = samples[uk(k)].field_uT;
    in.board[uk(k)] = params_.geometry[uk(k)].R_board_from_sensor * in.raw[uk(k)];
    in.var[uk(k)] = params_.noise[uk(k)].field_var_uT2;
  }
  process_quantity(Quantity::mag, in, t, dt, res);
  if (res.valid) {
    out.has_mag = true;
    out.field_uT = res.value;
    out.field_noise_var_uT2 = res.var;
    out.mag_sensor_mask = res.vote.included_mask;
  }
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
  if (all_primary_missing) out.state = SensorState::missing;
  else if (primary_down) out.state = SensorState::excluded;
  else if (suspect) out.state = SensorState::suspect;
  else out.state = SensorState::ok;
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
