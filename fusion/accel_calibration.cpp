#include "fusion/accel_calibration.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "fusion/mag_calibration.hpp"  // levenberg_marquardt
#include "fusion/rotation.hpp"

namespace imu::fusion {

namespace {

using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

double angle_deg(const Vec3& a, const Vec3& b) { return rad_to_deg(std::atan2(a.cross(b).norm(), a.dot(b))); }

// One pose as the fit sees it.
struct PoseTerm {
  Vec3 accel = Vec3::Zero();
  double norm_weight = 0.0;  // 1 / sigma of the norm residual
  bool on_face = false;
  Vec3 up = Vec3::Zero();
};

struct AccelProblem {
  std::span<const PoseTerm> terms;
  double gravity = kStandardGravity_mps2;
  double face_weight = 0.0;  // 1 / sigma of each component of the direction residual

  double operator()(const Vec12& x, Mat12* jtj, Vec12* jtr) const {
    const Vec3 b = x.head<3>();
    Mat3 C;
    C << x(3), x(4), x(5), x(6), x(7), x(8), x(9), x(10), x(11);
    double cost = 0.0;
    const bool want_j = jtj != nullptr && jtr != nullptr;
    if (want_j) {
      jtj->setZero();
      jtr->setZero();
    }
    for (const PoseTerm& t : terms) {
      const Vec3 d = t.accel - b;
      const Vec3 y = C * d;
      const double n = y.norm();
      if (n > 0.0) {
        const double r = t.norm_weight * (n - gravity);
        cost += r * r;
        if (want_j) {
          const Vec3 u = y / n;
          Vec12 j;
          j.head<3>() = -t.norm_weight * (C.transpose() * u);
          for (int row = 0; row < 3; ++row) j.segment<3>(3 + 3 * row) = t.norm_weight * u(row) * d;
          jtj->selfadjointView<Eigen::Lower>().rankUpdate(j);
          *jtr += r * j;
        }
      }
      if (!t.on_face) continue;
      for (int row = 0; row < 3; ++row) {
        const double r = face_weight * (y(row) - gravity * t.up(row));
        cost += r * r;
        if (!want_j) continue;
        Vec12 j = Vec12::Zero();
        j.head<3>() = -face_weight * C.row(row).transpose();
        j.segment<3>(3 + 3 * row) = face_weight * d;
        jtj->selfadjointView<Eigen::Lower>().rankUpdate(j);
        *jtr += r * j;
      }
    }
    if (want_j) *jtj = jtj->selfadjointView<Eigen::Lower>();
    return cost;
  }
};

}  // namespace

// ---- Faces --------------------------------------------------------------------------------------

Vec3 face_up_axis(int face) {
  Vec3 u = Vec3::Zero();
  if (face < 0 || face >= kAccelFaces) return u;
  u(face / 2) = (face % 2 == 0) ? 1.0 : -1.0;
  return u;
}

const char* face_name(int face) {
  static const char* const names[kAccelFaces] = {"+x up", "-x up", "+y up", "-y up", "+z up", "-z up"};
  return (face >= 0 && face < kAccelFaces) ? names[face] : "no face";
}

const char* face_instruction(int face) {
  static const char* const text[kAccelFaces] = {"stand the board on its -x edge, +x axis pointing up",
                                                "stand the board on its +x edge, -x axis pointing up",
                                                "stand the board on its -y edge, +y axis pointing up",
                                                "stand the board on its +y edge, -y axis pointing up",
                                                "lay the board flat, +z axis pointing up",
                                                "lay the board upside down, -z axis pointing up"};
  return (face >= 0 && face < kAccelFaces) ? text[face] : "";
}

int face_of(const Vec3& accel_mps2, double tolerance_deg) {
  if (!(accel_mps2.norm() > 0.0) || !accel_mps2.allFinite()) return -1;
  int axis = 0;
  accel_mps2.cwiseAbs().maxCoeff(&axis);
  const int face = 2 * axis + (accel_mps2(axis) > 0.0 ? 0 : 1);
  return angle_deg(accel_mps2, face_up_axis(face)) <= tolerance_deg ? face : -1;
}

std::string describe_missing_faces(FaceMask seen) {
  std::string s;
  for (int f = 0; f < kAccelFaces; ++f) {
    if ((seen >> f) & 1U) continue;
    if (!s.empty()) s += "; ";
    s += face_name(f);
    s += " (";
    s += face_instruction(f);
    s += ")";
  }
  return s.empty() ? "(none)" : s;
}

int count_distinct_orientations(std::span<const StaticPose> poses, double distinct_deg) {
  std::array<Vec3, AccelPoseCollector::kMaxPoses> reps{};
  std::size_t n_reps = 0;
  int count = 0;
  for (const StaticPose& p : poses) {
    bool known = false;
    for (std::size_t i = 0; i < n_reps; ++i) {
      if (angle_deg(reps[i], p.accel_mean_mps2) < distinct_deg) known = true;
    }
    if (known) continue;
    ++count;
    if (n_reps < reps.size()) reps[n_reps++] = p.accel_mean_mps2;
  }
  return count;
}

// ---- Collector ----------------------------------------------------------------------------------

AccelPoseCollector::AccelPoseCollector(const AccelCalibrationParams& params)
    : params_(params), detector_(params.still) {}

void AccelPoseCollector::restore(const State& state) {
  state_ = state;
  detector_.restore(state.detector);
}

void AccelPoseCollector::reset() { restore(State{}); }

void AccelPoseCollector::close_pose() {
  if (!state_.holding) return;
  state_.holding = false;
  const SampleStatistics& s = state_.current;
  if (s.accel_samples < params_.min_pose_samples) return;
  if (state_.pose_count >= kMaxPoses) {
    state_.overflow = true;
    return;
  }
  StaticPose& p = state_.poses[static_cast<std::size_t>(state_.pose_count++)];
  p.accel_mean_mps2 = s.accel_mean_mps2;
  p.accel_std_mps2 = s.accel_std_mps2();
  p.samples = s.accel_samples;
  p.face = face_of(p.accel_mean_mps2, params_.face_tolerance_deg);
}

void AccelPoseCollector::add(const ImuSample& sample) {
  const bool block_done = detector_.add(sample);
  state_.detector = detector_.state();
  if (!block_done) return;
  const SampleStatistics& block = detector_.last_block();
  if (!detector_.last_block_still() || block.accel_samples == 0) {
    close_pose();
    return;
  }
  if (state_.holding && angle_deg(block.accel_mean_mps2, state_.current.accel_mean_mps2) <= params_.pose_merge_deg) {
    state_.current.merge(block);
    return;
  }
  close_pose();  // still, but in a new orientation
  state_.current = block;
  state_.holding = true;
}

void AccelPoseCollector::finish() { close_pose(); }

FaceMask AccelPoseCollector::faces_seen() const {
  FaceMask m = 0;
  for (const StaticPose& p : poses()) {
    if (p.face >= 0) m = static_cast<FaceMask>(m | (1U << p.face));
  }
  return m;
}

int AccelPoseCollector::distinct_orientations() const {
  return count_distinct_orientations(poses(), params_.distinct_deg);
}

double AccelPoseCollector::progress() const {
  int n = 0;
  for (int f = 0; f < kAccelFaces; ++f) n += (faces_seen() >> f) & 1;
  return n / static_cast<double>(kAccelFaces);
}

// ---- Fit ----------------------------------------------------------------------------------------

const char* to_string(AccelFitStatus status) {
  switch (status) {
    case AccelFitStatus::kOk: return "ok";
    case AccelFitStatus::kTooFewOrientations: return "too few distinct orientations";
    case AccelFitStatus::kMissingFaces: return "faces missing";
    case AccelFitStatus::kIllConditioned: return "ill-conditioned";
    case AccelFitStatus::kResidualTooLarge: return "residual too large";
  }
  return "unknown";
}

namespace {

// The poses the fit can use (finite, non-zero, with samples), each with its face, and their
// indices into the poses given; fills the result's pose, orientation and face counts.
struct UsablePoses {
  std::vector<StaticPose> poses;
  std::vector<int> given_index;
};

UsablePoses usable_poses(std::span<const StaticPose> poses, const AccelCalibrationParams& params, AccelFitResult& r) {
  UsablePoses u;
  u.poses.reserve(poses.size());
  u.given_index.reserve(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const StaticPose& p = poses[i];
    if (!p.accel_mean_mps2.allFinite() || p.samples <= 0 || !(p.accel_mean_mps2.norm() > 0.0)) continue;
    u.given_index.push_back(static_cast<int>(i));
    StaticPose q = p;
    q.face = face_of(p.accel_mean_mps2, params.face_tolerance_deg);
    u.poses.push_back(q);
    if (q.face >= 0) r.faces_seen = static_cast<FaceMask>(r.faces_seen | (1U << q.face));
  }
  r.poses = static_cast<int>(u.poses.size());
  r.distinct_orientations = count_distinct_orientations(u.poses, params.distinct_deg);
  return u;
}

// All six faces and enough distinct orientations; false (status and message set) if not.
bool enough_poses(const AccelCalibrationParams& params, AccelFitResult& r) {
  if (r.faces_seen != kAllFaces) {
    r.status = AccelFitStatus::kMissingFaces;
    r.message = "accelerometer calibration needs the board still on all six faces; missing: " +
                describe_missing_faces(r.faces_seen);
    return false;
  }
  if (r.distinct_orientations < params.min_distinct_orientations) {
    r.status = AccelFitStatus::kTooFewOrientations;
    r.message = "only " + std::to_string(r.distinct_orientations) + " distinct orientations; need at least " +
                std::to_string(params.min_distinct_orientations);
    return false;
  }
  return true;
}

// Initial guess: [C | t] [a; 1] = g u over the face poses, linear least squares (the classic
// six-position method), then b = -C^-1 t. False (status and message set) when singular.
bool six_position_guess(std::span<const StaticPose> usable, double g, Vec3& b0, Mat3& C0, AccelFitResult& r) {
  Eigen::Matrix4d AAt = Eigen::Matrix4d::Zero();
  Eigen::Matrix<double, 3, 4> GAt = Eigen::Matrix<double, 3, 4>::Zero();
  for (const StaticPose& p : usable) {
    if (p.face < 0) continue;
    Eigen::Vector4d a;
    a << p.accel_mean_mps2, 1.0;
    AAt += a * a.transpose();
    GAt += (g * face_up_axis(p.face)) * a.transpose();
  }
  const Eigen::FullPivLU<Eigen::Matrix4d> lu(AAt);
  if (!lu.isInvertible()) {
    r.status = AccelFitStatus::kIllConditioned;
    r.message = "the face poses do not determine the calibration (degenerate readings)";
    return false;
  }
  const Eigen::Matrix<double, 3, 4> X = GAt * lu.inverse();
  C0 = X.leftCols<3>();
  const Eigen::FullPivLU<Mat3> c_lu(C0);
  if (!c_lu.isInvertible()) {
    r.status = AccelFitStatus::kIllConditioned;
    r.message = "the six-position solution is singular";
    return false;
  }
  b0 = -c_lu.solve(X.col(3));
  return true;
}

// Levenberg-Marquardt on the norm (all poses) and direction (face poses) residuals from the
// initial guess; sets bias, correction, the iterations and the scaled normal matrix's condition.
void refine_fit(std::span<const StaticPose> usable, const AccelCalibrationParams& params, const Vec3& b0,
                const Mat3& C0, AccelFitResult& r) {
  const double g = params.gravity_mps2;
  std::vector<PoseTerm> terms;
  terms.reserve(usable.size());
  for (const StaticPose& p : usable) {
    PoseTerm t;
    t.accel = p.accel_mean_mps2;
    const double n = static_cast<double>(std::max<std::int64_t>(p.samples, 1));
    const double sigma = std::max(params.norm_noise_floor_mps2, p.accel_std_mps2.norm() / std::sqrt(3.0 * n));
    t.norm_weight = 1.0 / sigma;
    t.on_face = p.face >= 0;
    t.up = face_up_axis(p.face);
    terms.push_back(t);
  }
  const double face_sigma = g * std::sin(deg_to_rad(std::max(params.face_alignment_deg, 1e-3)));
  const AccelProblem problem{terms, g, 1.0 / face_sigma};
  Vec12 x0;
  x0.head<3>() = b0;
  for (int row = 0; row < 3; ++row) x0.segment<3>(3 + 3 * row) = C0.row(row).transpose();
  const LmOutcome<12> lm = levenberg_marquardt<12>(problem, x0, params.lm);
  r.lm_iterations = lm.iterations;
  r.lm_converged = lm.converged;
  r.bias_mps2 = lm.x.head<3>();
  for (int row = 0; row < 3; ++row) r.correction.row(row) = lm.x.segment<3>(3 + 3 * row).transpose();

  // Conditioning of the scaled normal matrix.
  const Vec12 diag = lm.normal_matrix.diagonal().cwiseMax(std::numeric_limits<double>::min());
  const Vec12 s = diag.cwiseSqrt().cwiseInverse();
  const Mat12 Hs = s.asDiagonal() * lm.normal_matrix * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Mat12> es(Hs, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues().minCoeff();
  r.condition_number = lo > 0.0 ? es.eigenvalues().maxCoeff() / lo : std::numeric_limits<double>::infinity();
}

// The calibrated poses against gravity: RMS and worst norm residual, RMS face angle.
void fill_residuals(const UsablePoses& usable, double g, AccelFitResult& r) {
  double ss = 0.0;
  double worst = 0.0;
  double ss_angle = 0.0;
  int n_face = 0;
  for (std::size_t i = 0; i < usable.poses.size(); ++i) {
    const StaticPose& p = usable.poses[i];
    const Vec3 a = r.correction * (p.accel_mean_mps2 - r.bias_mps2);
    const double e = a.norm() - g;
    ss += e * e;
    if (std::abs(e) > worst) {
      worst = std::abs(e);
      r.worst_pose = usable.given_index[i];
    }
    if (p.face >= 0) {
      const double ang = angle_deg(a, face_up_axis(p.face));
      ss_angle += ang * ang;
      ++n_face;
    }
  }
  r.residual_mps2 = std::sqrt(ss / static_cast<double>(usable.poses.size()));
  r.max_abs_residual_mps2 = worst;
  r.face_residual_deg = n_face > 0 ? std::sqrt(ss_angle / n_face) : 0.0;
}

// The quality gates: status ok, or what failed and what to do.
void judge_fit(std::span<const StaticPose> poses, const AccelCalibrationParams& params, AccelFitResult& r) {
  if (!r.bias_mps2.allFinite() || !r.correction.allFinite() || !(r.condition_number < 1e12)) {
    r.status = AccelFitStatus::kIllConditioned;
    char buf[96];
    std::snprintf(buf, sizeof buf, "fit ill-conditioned (condition number %.3g)", r.condition_number);
    r.message = buf;
    return;
  }
  if (!(r.max_abs_residual_mps2 <= params.max_pose_residual_mps2)) {
    r.status = AccelFitStatus::kResidualTooLarge;
    const Vec3 a = poses[static_cast<std::size_t>(r.worst_pose)].accel_mean_mps2;
    char buf[240];
    std::snprintf(buf, sizeof buf,
                  "pose %d (raw %.2f, %.2f, %.2f m/s^2) disagrees with gravity by %.3f m/s^2 "
                  "after calibration (limit %.3f): the board was probably moving or touched; "
                  "repeat that pose",
                  r.worst_pose, a.x(), a.y(), a.z(), r.max_abs_residual_mps2, params.max_pose_residual_mps2);
    r.message = buf;
    return;
  }
  if (!(r.face_residual_deg <= params.max_face_residual_deg)) {
    r.status = AccelFitStatus::kResidualTooLarge;
    char buf[240];
    std::snprintf(buf, sizeof buf,
                  "the calibrated faces lean %.2f deg RMS from their axes (limit %.2f): the tilted "
                  "poses contradict the faces; were the faces flat and every pose still?",
                  r.face_residual_deg, params.max_face_residual_deg);
    r.message = buf;
    return;
  }
  if (!(r.residual_mps2 <= params.max_residual_mps2)) {
    r.status = AccelFitStatus::kResidualTooLarge;
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "calibrated poses disagree with gravity by %.3f m/s^2 RMS (limit %.3f): was "
                  "every pose still, and is gravity %.5f m/s^2 here?",
                  r.residual_mps2, params.max_residual_mps2, params.gravity_mps2);
    r.message = buf;
    return;
  }
  r.status = AccelFitStatus::kOk;
}

}  // namespace

AccelFitResult fit_accel_calibration(std::span<const StaticPose> poses, const AccelCalibrationParams& params) {
  AccelFitResult r;
  const UsablePoses usable = usable_poses(poses, params, r);
  if (!enough_poses(params, r)) return r;
  Vec3 b0 = Vec3::Zero();
  Mat3 C0 = Mat3::Identity();
  if (!six_position_guess(usable.poses, params.gravity_mps2, b0, C0, r)) return r;
  refine_fit(usable.poses, params, b0, C0, r);
  fill_residuals(usable, params.gravity_mps2, r);
  judge_fit(poses, params, r);
  return r;
}

}  // namespace imu::fusion
