// imuctl evaluate: scores an estimate against ground truth by the BROAD rule.
//
//   imuctl evaluate --output OUT.csv --truth TRUTH.csv [--skip-s S] [--json]
//
// Both files hold t,qw,qx,qy,qz (q_world_from_board; more columns ignored; plain or gzip).
// The rule is BROAD's own (fusion/attitude_error.hpp, Laidig et al. 2021): per truth sample
// e = q_est ⊗ q_true⁻¹, total 2·acos|e_w|, heading 2·atan|e_z/e_w|, inclination
// 2·acos√(e_w²+e_z²); RMS in degrees over the scored samples (tools::score_estimate, the
// scoring of accuracy_benchmark too). BROAD has no alignment step:
// the estimate is paired with the truth by time only (the estimate row nearest to each truth
// row, within half the estimate's mean sample period), and no heading offset is removed.
// Scored: truth rows with a quaternion, movement = 1 when the truth has a `movement` column
// (BROAD), and t >= first truth t + S (S = --skip-s, default 0: the simulated benchmarks use
// 15 to leave out the start-up).
// When the estimate has the columns att_sigma_{x,y,z}_deg (imuctl replay and simulate write
// them: the filter's reported 1 sigma about the world axes), the honesty of that covariance
// too: RMS of the error's rotation vector over RMS of the reported sigma, per world axis and
// in total (tools::sigma_ratio; 1 = honest, above 1 = overconfident), over the same pairs.
// Exit status: 0 scored, 2 usage, 65 bad or unscorable input (naming file, line, column).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fusion/attitude_error.hpp"
#include "hal/recording/replay_csv.hpp"
#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace imu::tools {
namespace {

struct EvaluateOptions {
  std::string output;
  std::string truth;
  double skip_s = 0.0;
  double max_offset_s = -1.0;  // < 0: half the estimate's mean period
  bool json = false;
};

int run_evaluate(const EvaluateOptions& o) {
  hal::QuaternionSeries est;
  hal::QuaternionSeries truth;
  std::vector<fusion::Vec3> sigma_deg;
  try {
    est = hal::read_quaternion_csv(o.output);
    truth = hal::read_quaternion_csv(o.truth);
    sigma_deg = read_sigma_columns(o.output);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl evaluate: %s\n", e.what());
    return kExitDataError;
  }
  if (est.t_s.empty() || truth.t_s.empty()) {
    std::fprintf(stderr, "imuctl evaluate: %s has no rows\n", (est.t_s.empty() ? o.output : o.truth).c_str());
    return kExitDataError;
  }
  const EstimateScore scored = score_estimate(est.t_s, est.q, truth, o.skip_s, o.max_offset_s);
  const fusion::AttitudeScore& score = scored.score;
  const std::size_t n_truth = scored.truth_rows;
  const double max_offset_s = scored.max_offset_s;
  if (score.rmse.samples == 0) {
    std::fprintf(stderr,
                 "imuctl evaluate: no truth sample to score (%zu truth rows after the first %.3g s, %zu without an "
                 "estimate within %.3g s)\n",
                 n_truth, o.skip_s, score.unmatched, max_offset_s);
    return kExitDataError;
  }
  // The covariance's honesty, when the estimate reports its sigma (imuctl replay and simulate do).
  SigmaRatio ratio;
  if (sigma_deg.size() == est.t_s.size()) ratio = sigma_ratio(est.t_s, est.q, sigma_deg, truth, o.skip_s, max_offset_s);
  if (o.json) {
    nlohmann::json j = {{"total_deg", score.rmse.total_deg},
                        {"heading_deg", score.rmse.heading_deg},
                        {"inclination_deg", score.rmse.inclination_deg},
                        {"samples", score.rmse.samples},
                        {"unmatched", score.unmatched},
                        {"skip_s", o.skip_s},
                        {"max_time_offset_s", max_offset_s},
                        {"output", o.output},
                        {"truth", o.truth}};
    if (ratio.samples > 0)
      j["sigma_ratio"] = {{"x", ratio.axis[0]},
                          {"y", ratio.axis[1]},
                          {"z", ratio.axis[2]},
                          {"total", ratio.total},
                          {"samples", ratio.samples}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("RMSE (BROAD rule) of %s against %s, %zu samples after %.3g s:\n", o.output.c_str(), o.truth.c_str(),
                score.rmse.samples, o.skip_s);
    std::printf("  total        %.4f deg\n  heading      %.4f deg\n  inclination  %.4f deg\n", score.rmse.total_deg,
                score.rmse.heading_deg, score.rmse.inclination_deg);
    if (ratio.samples > 0)
      std::printf("  RMS error / RMS reported sigma (world axes): x %.3f  y %.3f  z %.3f  total %.3f (%zu samples)\n",
                  ratio.axis[0], ratio.axis[1], ratio.axis[2], ratio.total, ratio.samples);
    if (score.unmatched > 0)
      std::printf("  (%zu truth samples had no estimate within %.3g s and were left out)\n", score.unmatched,
                  max_offset_s);
  }
  return kExitOk;
}

const RegisterCommand kEvaluate{
    "evaluate", 45, [](CLI::App& app) -> CommandRunner {
      auto o = std::make_shared<EvaluateOptions>();
      CLI::App* sub = app.add_subcommand("evaluate", "Score an estimate against ground truth (BROAD rule)");
      sub->add_option("--output,-o", o->output, "Estimate CSV (t,qw,qx,qy,qz,...), e.g. from imuctl replay")
          ->required();
      sub->add_option("--truth,-t", o->truth, "Truth CSV (t,qw,qx,qy,qz[,movement]), e.g. from imuctl simulate")
          ->required();
      sub->add_option("--skip-s", o->skip_s, "Leave out the first S seconds of the truth")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      sub->add_option("--max-offset-s", o->max_offset_s,
                      "Largest time difference between paired rows (default: half the estimate's period)");
      sub->add_flag("--json", o->json, "Print one JSON object");
      sub->footer(
          "Errors: total 2*acos|e_w|, heading 2*atan|e_z/e_w|, inclination 2*acos(sqrt(e_w^2+e_z^2)) of "
          "e = q_est * q_true^-1, RMS in degrees; no alignment step (BROAD).\n"
          "Example:\n  imuctl evaluate --output estimate.csv --truth truth.csv --skip-s 15");
      return [o]() { return run_evaluate(*o); };
    }};

}  // namespace
}  // namespace imu::tools
