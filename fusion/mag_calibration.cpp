#include "fusion/mag_calibration.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "fusion/rotation.hpp"

namespace imu::fusion {

namespace {

using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat9 = Eigen::Matrix<double, 9, 9>;
using Vec10 = Eigen::Matrix<double, 10, 1>;
using Mat10 = Eigen::Matrix<double, 10, 10>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

// ---- Sphere partition -----------------------------------------------------------------------

std::array<Vec3, kCoverageRegions> make_region_directions() {
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  const double iphi = 1.0 / phi;
  std::array<Vec3, kCoverageRegions> d{};
  int k = 0;
  // Icosahedron vertices: cyclic permutations of (0, +-1, +-phi).
  for (int s1 = -1; s1 <= 1; s1 += 2) {
    for (int s2 = -1; s2 <= 1; s2 += 2) {
      const double a = s1 * 1.0;
      const double b = s2 * phi;
      d[static_cast<std::size_t>(k++)] = Vec3(0.0, a, b);
      d[static_cast<std::size_t>(k++)] = Vec3(a, b, 0.0);
      d[static_cast<std::size_t>(k++)] = Vec3(b, 0.0, a);
    }
  }
  // Its face centres are the dodecahedron's vertices: (+-1, +-1, +-1) and cyclic
  // permutations of (0, +-1/phi, +-phi).
  for (int sx = -1; sx <= 1; sx += 2) {
    for (int sy = -1; sy <= 1; sy += 2) {
      for (int sz = -1; sz <= 1; sz += 2) d[static_cast<std::size_t>(k++)] = Vec3(sx, sy, sz);
    }
  }
  for (int s1 = -1; s1 <= 1; s1 += 2) {
    for (int s2 = -1; s2 <= 1; s2 += 2) {
      const double a = s1 * iphi;
      const double b = s2 * phi;
      d[static_cast<std::size_t>(k++)] = Vec3(0.0, a, b);
      d[static_cast<std::size_t>(k++)] = Vec3(a, b, 0.0);
      d[static_cast<std::size_t>(k++)] = Vec3(b, 0.0, a);
    }
  }
  for (Vec3& v : d) v.normalize();
  return d;
}

const std::array<Vec3, kCoverageRegions>& region_directions() {
  static const std::array<Vec3, kCoverageRegions> directions = make_region_directions();
  return directions;
}

const char* axis_name(int axis, bool positive) {
  static const char* const names[3][2] = {{"-x", "+x"}, {"-y", "+y"}, {"-z", "+z"}};
  return names[axis][positive ? 1 : 0];
}

// ---- Shared helpers ---------------------------------------------------------------------------

// Centre and scale that bring the data near the unit sphere: keeps every fit well scaled
// whatever the units and the hard iron.
struct Normalisation {
  Vec3 mean = Vec3::Zero();
  double scale = 1.0;
};

Normalisation normalisation_of(std::span<const Vec3> m) {
  Normalisation n;
  if (m.empty()) return n;
  for (const Vec3& v : m) n.mean += v;
  n.mean /= static_cast<double>(m.size());
  double ss = 0.0;
  for (const Vec3& v : m) ss += (v - n.mean).squaredNorm();
  n.scale = std::sqrt(ss / static_cast<double>(m.size()));
  if (!(n.scale > 0.0)) n.scale = 1.0;
  return n;
}

Mat3 symmetric_from(const Eigen::Ref<const Eigen::Matrix<double, 6, 1>>& l) {
  Mat3 L;
  L << l(0), l(3), l(4), l(3), l(1), l(5), l(4), l(5), l(2);
  return L;
}

Eigen::Matrix<double, 6, 1> six_from(const Mat3& L) {
  Eigen::Matrix<double, 6, 1> l;
  l << L(0, 0), L(1, 1), L(2, 2), 0.5 * (L(0, 1) + L(1, 0)), 0.5 * (L(0, 2) + L(2, 0)), 0.5 * (L(1, 2) + L(2, 1));
  return l;
}

// Symmetric square root of a symmetric positive definite matrix; false if not definite.
bool sqrt_spd(const Mat3& M, Mat3& root) {
  const Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (M + M.transpose()));
  if (es.info() != Eigen::Success) return false;
  const Vec3 ev = es.eigenvalues();
  if (!(ev.minCoeff() > 0.0) || !ev.allFinite()) return false;
  root = es.eigenvectors() * ev.cwiseSqrt().asDiagonal() * es.eigenvectors().transpose();
  return true;
}

// The residual statistics of a finished calibration, in microtesla.
void fill_residuals(std::span<const Vec3> m, MagFitResult& r) {
  double ss = 0.0;
  double worst = 0.0;
  for (const Vec3& v : m) {
    const double e = (r.soft_iron * (v - r.hard_iron_uT)).norm() - r.field_norm_uT;
    ss += e * e;
    worst = std::max(worst, std::abs(e));
  }
  r.residual_uT = m.empty() ? 0.0 : std::sqrt(ss / static_cast<double>(m.size()));
  r.max_abs_residual_uT = worst;
}

// From the normalised-space unit-sphere parameters (b', L') to the magcal form.
bool finish_from_normalised(const Normalisation& nz, const Vec3& b_n, const Mat3& L_n, MagFitResult& r) {
  const Mat3 L = L_n / nz.scale;  // |L (m - b)| = 1 on the fitted ellipsoid, physical units
  const double det = L.determinant();
  if (!(det > 0.0) || !std::isfinite(det)) return false;
  Mat3 L_sym = 0.5 * (L + L.transpose());
  const Eigen::SelfAdjointEigenSolver<Mat3> es(L_sym);
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 0.0)) return false;
  r.field_norm_uT = std::cbrt(1.0 / det);  // geometric mean semi-axis: det(soft_iron) = 1
  r.soft_iron = r.field_norm_uT * L_sym;
  r.hard_iron_uT = nz.mean + nz.scale * b_n;
  return r.soft_iron.allFinite() && r.hard_iron_uT.allFinite();
}

// LM problem: x = [b' (3), l11 l22 l33 l12 l13 l23] in normalised coordinates; residual
// r = rho (|L (p - b')| - 1) with rho = det(L)^(-1/3). With soft_iron = rho L (det 1) this is
// exactly |soft_iron (p - b')| - rho: the reported residual, so the refinement minimises the
// figure it reports, and the scale of L is not free (it sets the radius rho).
struct UnitSphereProblem {
  std::span<const Vec3> points;  // normalised

  double operator()(const Vec9& x, Mat9* jtj, Vec9* jtr) const {
    const Vec3 b = x.head<3>();
    const Mat3 L = symmetric_from(x.tail<6>());
    const double det = L.determinant();
    if (!(det > 0.0)) return std::numeric_limits<double>::infinity();
    const double rho = std::cbrt(1.0 / det);
    const bool want_j = jtj != nullptr && jtr != nullptr;
    Eigen::Matrix<double, 6, 1> drho = Eigen::Matrix<double, 6, 1>::Zero();
    if (want_j) {
      // d det / dL = det L^-T; for the symmetric parameters an off-diagonal entry counts twice.
      const Mat3 Li = L.inverse();
      drho << Li(0, 0), Li(1, 1), Li(2, 2), 2.0 * Li(0, 1), 2.0 * Li(0, 2), 2.0 * Li(1, 2);
      drho *= -rho / 3.0;
      jtj->setZero();
      jtr->setZero();
    }
    double cost = 0.0;
    for (const Vec3& p : points) {
      const Vec3 d = p - b;
      const Vec3 y = L * d;
      const double n = y.norm();
      if (!(n > 0.0)) continue;
      const double r = rho * (n - 1.0);
      cost += r * r;
      if (!want_j) continue;
      const Vec3 u = y / n;
      Vec9 j;
      j.head<3>() = -rho * (L * u);  // L symmetric: d|Ld|/db = -(L^T u)
      j(3) = u(0) * d(0);
      j(4) = u(1) * d(1);
      j(5) = u(2) * d(2);
      j(6) = u(0) * d(1) + u(1) * d(0);
      j(7) = u(0) * d(2) + u(2) * d(0);
      j(8) = u(1) * d(2) + u(2) * d(1);
      j.tail<6>() = rho * j.tail<6>() + (n - 1.0) * drho;
      jtj->selfadjointView<Eigen::Lower>().rankUpdate(j);
      *jtr += r * j;
    }
    if (want_j) *jtj = jtj->selfadjointView<Eigen::Lower>();
    return cost;
  }
};

struct RefineOutcome {
  bool ok = false;
  Vec3 b_n = Vec3::Zero();
  Mat3 L_n = Mat3::Identity();
  LmOutcome<9> lm;
};

RefineOutcome refine_normalised(std::span<const Vec3> points_n, const Vec3& b0, const Mat3& L0,
                                const LmOptions& options) {
  RefineOutcome out;
  Vec9 x0;
  x0.head<3>() = b0;
  x0.tail<6>() = six_from(L0);
  const UnitSphereProblem problem{points_n};
  out.lm = levenberg_marquardt<9>(problem, x0, options);
  out.b_n = out.lm.x.head<3>();
  out.L_n = symmetric_from(out.lm.x.tail<6>());
  out.ok = out.lm.x.allFinite();
  return out;
}

// One-sigma parameter uncertainties and conditioning from the normal matrix.
void fill_uncertainty(const RefineOutcome& ro, std::size_t n, double scale, MagFitResult& r) {
  const Mat9& H = ro.lm.normal_matrix;
  const Vec9 diag = H.diagonal().cwiseMax(std::numeric_limits<double>::min());
  const Vec9 inv_sqrt = diag.cwiseSqrt().cwiseInverse();
  const Mat9 Hs = inv_sqrt.asDiagonal() * H * inv_sqrt.asDiagonal();  // unit diagonal
  const Eigen::SelfAdjointEigenSolver<Mat9> es(Hs, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues().minCoeff();
  const double hi = es.eigenvalues().maxCoeff();
  r.condition_number = lo > 0.0 ? hi / lo : std::numeric_limits<double>::infinity();
  if (n <= 9 || !(lo > 0.0)) {
    r.soft_iron_sigma = std::numeric_limits<double>::infinity();
    r.hard_iron_sigma_uT = std::numeric_limits<double>::infinity();
    return;
  }
  const double sigma2 = ro.lm.cost / static_cast<double>(n - 9);
  const Mat9 cov = sigma2 * (inv_sqrt.asDiagonal() * Hs.inverse() * inv_sqrt.asDiagonal());
  const Vec9 sd = cov.diagonal().cwiseMax(0.0).cwiseSqrt();
  r.hard_iron_sigma_uT = sd.head<3>().maxCoeff() * scale;
  // soft_iron = (R / s) L': an entry of L' is uncertain relative to its size like the soft
  // iron entry relative to 1.
  const double l_scale = std::cbrt(std::abs(ro.L_n.determinant()));
  r.soft_iron_sigma = l_scale > 0.0 ? sd.tail<6>().maxCoeff() / l_scale : std::numeric_limits<double>::infinity();
}

// Per axis, the middle of the 2nd and 98th percentiles: the min/max centre of the thesis,
// but not dragged away by a few spikes.
Vec3 robust_midrange(std::span<const Vec3> m) {
  Vec3 centre = Vec3::Zero();
  std::vector<double> axis(m.size());
  const std::size_t lo_i = m.size() / 50;
  const std::size_t hi_i = m.size() - 1 - lo_i;
  for (int a = 0; a < 3; ++a) {
    for (std::size_t i = 0; i < m.size(); ++i) axis[i] = m[i](a);
    std::nth_element(axis.begin(), axis.begin() + static_cast<std::ptrdiff_t>(lo_i), axis.end());
    const double lo = axis[lo_i];
    std::nth_element(axis.begin(), axis.begin() + static_cast<std::ptrdiff_t>(hi_i), axis.end());
    centre(a) = 0.5 * (lo + axis[hi_i]);
  }
  return centre;
}

double median_of(std::vector<double>& v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

std::string format(const char* fmt, double a, double b = 0.0, double c = 0.0, double d = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, fmt, a, b, c, d);
  return buf;
}

std::string coverage_advice(const CoverageReport& c) {
  std::string s = "field directions never seen (sensor axes): " + describe_missing_regions(c) +
                  ". Turn the board so that each of these sensor directions points along the "
                  "local magnetic field (north, dipping downwards in the northern hemisphere)";
  return s;
}

std::string one_axis_message(const CoverageReport& c) {
  return "the field directions lie in one plane or cone (spread out of it " + format("%.3f", c.out_of_plane_spread) +
         "): the board was turned about one axis only, "
         "near sensor " +
         describe_direction(c.thinnest_axis) +
         "; also tilt it about two other axes (point +x, +y and +z up and down in turn)";
}

}  // namespace

// ---- Coverage ---------------------------------------------------------------------------------

Vec3 coverage_region_direction(int region) {
  return region_directions()[static_cast<std::size_t>(std::clamp(region, 0, kCoverageRegions - 1))];
}

int coverage_region_of(const Vec3& direction) {
  const auto& dirs = region_directions();
  int best = 0;
  double best_dot = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < kCoverageRegions; ++i) {
    const double dot = dirs[static_cast<std::size_t>(i)].dot(direction);
    if (dot > best_dot) {
      best_dot = dot;
      best = i;
    }
  }
  return best;
}

std::string describe_direction(const Vec3& direction) {
  const double n = direction.norm();
  if (!(n > 0.0)) return "(none)";
  const Vec3 u = direction / n;
  int axis = 0;
  u.cwiseAbs().maxCoeff(&axis);
  std::string s = axis_name(axis, u(axis) > 0.0);
  Vec3 rest = u;
  rest(axis) = 0.0;
  const double tilt_deg = rad_to_deg(std::atan2(rest.norm(), std::abs(u(axis))));
  if (tilt_deg < 8.0) return s;
  char buf[32];
  std::snprintf(buf, sizeof buf, " %.0f deg towards ", tilt_deg);
  s += buf;
  const double rn = rest.norm();
  for (int i = 0; i < 3; ++i) {
    if (i != axis && std::abs(rest(i)) > 0.3 * rn) s += axis_name(i, rest(i) > 0.0);
  }
  return s;
}

CoverageReport measure_coverage(std::span<const Vec3> field_uT, const Vec3& centre_uT, const Mat3& soft_iron,
                                int min_samples_per_region) {
  CoverageReport c;
  Vec3 sum = Vec3::Zero();
  Mat3 outer = Mat3::Zero();
  std::size_t n = 0;
  for (const Vec3& m : field_uT) {
    const Vec3 v = soft_iron * (m - centre_uT);
    const double norm = v.norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) continue;
    const Vec3 u = v / norm;
    ++c.samples_per_region[static_cast<std::size_t>(coverage_region_of(u))];
    sum += u;
    outer += u * u.transpose();
    ++n;
  }
  c.samples = n;
  const int need = std::max(min_samples_per_region, 1);
  for (int i = 0; i < kCoverageRegions; ++i) {
    if (c.samples_per_region[static_cast<std::size_t>(i)] >= need) {
      c.hit_mask |= RegionMask{1} << i;
      ++c.regions_hit;
    }
  }
  c.fraction = static_cast<double>(c.regions_hit) / kCoverageRegions;
  if (n >= 3) {
    const double dn = static_cast<double>(n);
    const Vec3 mean = sum / dn;
    const Mat3 cov = outer / dn - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
    if (es.info() == Eigen::Success) {
      c.out_of_plane_spread = std::sqrt(std::max(es.eigenvalues()(0), 0.0));
      c.thinnest_axis = es.eigenvectors().col(0);
    }
  }
  return c;
}

std::string describe_missing_regions(const CoverageReport& coverage) {
  std::string s;
  for (int i = 0; i < kCoverageRegions; ++i) {
    if ((coverage.hit_mask >> i) & 1U) continue;
    if (!s.empty()) s += "; ";
    s += describe_direction(coverage_region_direction(i));
  }
  return s.empty() ? "(none)" : s;
}

const char* to_string(MagFitStatus status) {
  switch (status) {
    case MagFitStatus::kOk: return "ok";
    case MagFitStatus::kTooFewSamples: return "too few samples";
    case MagFitStatus::kInsufficientCoverage: return "insufficient orientation coverage";
    case MagFitStatus::kNotAnEllipsoid: return "not an ellipsoid";
    case MagFitStatus::kIllConditioned: return "ill-conditioned";
    case MagFitStatus::kImplausible: return "implausible distortion";
  }
  return "unknown";
}

// ---- Algebraic fit (Li & Griffiths 2004) --------------------------------------------------------

MagFitResult fit_ellipsoid_algebraic(std::span<const Vec3> field_uT) {
  MagFitResult r;
  r.samples = field_uT.size();
  if (field_uT.size() < 10) {
    r.status = MagFitStatus::kTooFewSamples;
    r.message = "an ellipsoid needs at least 10 samples";
    return r;
  }
  const Normalisation nz = normalisation_of(field_uT);
  // Quadric a x^2 + b y^2 + c z^2 + 2f yz + 2g xz + 2h xy + 2p x + 2q y + 2r z + d = 0,
  // v = [a b c f g h p q r d]; S = D^T D accumulated row by row.
  Mat10 S = Mat10::Zero();
  for (const Vec3& m : field_uT) {
    const Vec3 p = (m - nz.mean) / nz.scale;
    Vec10 row;
    row << p.x() * p.x(), p.y() * p.y(), p.z() * p.z(), 2 * p.y() * p.z(), 2 * p.x() * p.z(), 2 * p.x() * p.y(),
        2 * p.x(), 2 * p.y(), 2 * p.z(), 1.0;
    S.selfadjointView<Eigen::Lower>().rankUpdate(row);
  }
  S = S.selfadjointView<Eigen::Lower>();
  // Constraint k J - I^2 = 1 with k = 4 (v1^T C1 v1 = 1 on the quadratic terms).
  Mat6 C1 = Mat6::Zero();
  C1.topLeftCorner<3, 3>().setConstant(1.0);  // k/2 - 1 = 1
  C1.topLeftCorner<3, 3>().diagonal().setConstant(-1.0);
  C1.bottomRightCorner<3, 3>().diagonal().setConstant(-4.0);
  const Mat6 S11 = S.topLeftCorner<6, 6>();
  const Eigen::Matrix<double, 6, 4> S12 = S.topRightCorner<6, 4>();
  const Eigen::Matrix4d S22 = S.bottomRightCorner<4, 4>();
  const Eigen::FullPivLU<Eigen::Matrix4d> S22_lu(S22);
  if (!S22_lu.isInvertible()) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "the samples lie in one plane: no ellipsoid is determined";
    return r;
  }
  const Eigen::Matrix<double, 4, 6> S22inv_S21 = S22_lu.solve(S12.transpose());
  const Mat6 reduced = S11 - S12 * S22inv_S21;
  const Mat6 E = C1.inverse() * reduced;
  const Eigen::EigenSolver<Mat6> es(E);
  if (es.info() != Eigen::Success) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "the ellipsoid eigenproblem did not converge";
    return r;
  }
  // Admissible: real eigenvector with v1^T C1 v1 > 0 (then lambda = v^T S v >= 0); the
  // least-squares solution is the smallest such lambda.
  int best = -1;
  double best_cost = std::numeric_limits<double>::infinity();
  Eigen::Matrix<double, 6, 1> v1 = Eigen::Matrix<double, 6, 1>::Zero();
  for (int i = 0; i < 6; ++i) {
    const Eigen::Matrix<double, 6, 1> cand = es.eigenvectors().col(i).real();
    const double imag = es.eigenvectors().col(i).imag().norm();
    if (imag > 1e-9 * std::max(cand.norm(), 1e-300)) continue;
    const double q = cand.dot(C1 * cand);
    if (!(q > 0.0)) continue;
    Vec10 v;
    v.head<6>() = cand;
    v.tail<4>() = -S22inv_S21 * cand;
    const double cost = v.dot(S * v) / q;
    if (cost < best_cost) {
      best_cost = cost;
      best = i;
      v1 = cand;
    }
  }
  if (best < 0) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "no ellipsoid fits the samples (the best quadric is not an ellipsoid)";
    return r;
  }
  const Eigen::Vector4d v2 = -S22inv_S21 * v1;
  Mat3 M;
  M << v1(0), v1(5), v1(4), v1(5), v1(1), v1(3), v1(4), v1(3), v1(2);
  const Vec3 u(v2(0), v2(1), v2(2));
  const double d = v2(3);
  const Eigen::FullPivLU<Mat3> M_lu(M);
  if (!M_lu.isInvertible()) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "the fitted quadric has no centre";
    return r;
  }
  const Vec3 centre_n = -M_lu.solve(u);
  const double k0 = centre_n.dot(M * centre_n) - d;  // (p - c)^T M (p - c) = k0
  Mat3 L_n;
  if (!(std::abs(k0) > 0.0) || !sqrt_spd(M / k0, L_n) || !finish_from_normalised(nz, centre_n, L_n, r)) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "the fitted quadric is not an ellipsoid";
    return r;
  }
  fill_residuals(field_uT, r);
  r.algebraic_residual_uT = r.residual_uT;
  r.status = MagFitStatus::kOk;
  return r;
}

// ---- Refinement ---------------------------------------------------------------------------------

MagFitResult refine_mag_calibration(std::span<const Vec3> field_uT, const MagFitResult& initial,
                                    const LmOptions& options) {
  MagFitResult r = initial;
  r.samples = field_uT.size();
  if (field_uT.size() < 10) {
    r.status = MagFitStatus::kTooFewSamples;
    r.message = "refinement needs at least 10 samples";
    return r;
  }
  const Normalisation nz = normalisation_of(field_uT);
  std::vector<Vec3> pn(field_uT.size());
  for (std::size_t i = 0; i < field_uT.size(); ++i) pn[i] = (field_uT[i] - nz.mean) / nz.scale;
  const Mat3 A0 = 0.5 * (initial.soft_iron + initial.soft_iron.transpose());
  double R0 = initial.field_norm_uT;
  if (!(R0 > 0.0)) {
    double sum = 0.0;
    for (const Vec3& m : field_uT) sum += (A0 * (m - initial.hard_iron_uT)).norm();
    R0 = sum / static_cast<double>(field_uT.size());
  }
  const Vec3 b0 = (initial.hard_iron_uT - nz.mean) / nz.scale;
  const Mat3 L0 = (nz.scale / R0) * A0;
  const RefineOutcome ro = refine_normalised(pn, b0, L0, options);
  r.lm_iterations = ro.lm.iterations;
  r.lm_converged = ro.lm.converged;
  if (!ro.ok || !finish_from_normalised(nz, ro.b_n, ro.L_n, r)) {
    r.status = MagFitStatus::kNotAnEllipsoid;
    r.message = "the refinement left the space of ellipsoids";
    return r;
  }
  fill_uncertainty(ro, pn.size(), nz.scale, r);
  fill_residuals(field_uT, r);
  r.status = MagFitStatus::kOk;
  r.message.clear();
  return r;
}

// ---- Pipeline -----------------------------------------------------------------------------------

namespace {

// Before any fit, whether the data can determine an ellipsoid at all: coverage about the
// min/max centre (cheap). False (status and message set) if not.
bool enough_coverage_to_fit(std::span<const Vec3> m, const MagFitParams& params, MagFitResult& r) {
  const CoverageReport pre = measure_coverage(m, robust_midrange(m), Mat3::Identity(), params.min_samples_per_region);
  r.coverage = pre;
  if (pre.out_of_plane_spread < params.min_out_of_plane_spread) {
    r.status = MagFitStatus::kInsufficientCoverage;
    r.message = "insufficient orientation coverage: " + one_axis_message(pre) + "; " + coverage_advice(pre);
    return false;
  }
  if (pre.fraction < params.min_coverage) {
    r.status = MagFitStatus::kInsufficientCoverage;
    r.message = "insufficient orientation coverage: " + std::to_string(pre.regions_hit) + " of " +
                std::to_string(kCoverageRegions) + " field-direction regions seen (" +
                format("%.0f %%, need %.0f %%", 100.0 * pre.fraction, 100.0 * params.min_coverage) + "); " +
                coverage_advice(pre);
    return false;
  }
  return true;
}

// The samples within outlier_sigma robust standard deviations (median absolute deviation) of
// the fitted sphere's radius.
std::vector<Vec3> inliers_of(std::span<const Vec3> m, const MagFitResult& r, double outlier_sigma) {
  std::vector<double> res(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) res[i] = (r.soft_iron * (m[i] - r.hard_iron_uT)).norm() - r.field_norm_uT;
  std::vector<double> tmp = res;
  const double med = median_of(tmp);
  for (double& e : tmp) e = std::abs(e - med);  // same values, order irrelevant
  const double sigma = 1.4826 * median_of(tmp);
  const double limit = std::max(outlier_sigma * sigma, 1e-6 * r.field_norm_uT);
  std::vector<Vec3> inliers;
  inliers.reserve(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (std::abs(res[i] - med) <= limit) inliers.push_back(m[i]);
  }
  return inliers;
}

// The calibrated field's coverage, conditioning and shape; status ok or what failed.
void judge_fit(std::span<const Vec3> kept, const MagFitParams& params, MagFitResult& r) {
  r.coverage = measure_coverage(kept, r.hard_iron_uT, r.soft_iron, params.min_samples_per_region);
  if (r.coverage.out_of_plane_spread < params.min_out_of_plane_spread) {
    r.status = MagFitStatus::kInsufficientCoverage;
    r.message = "insufficient orientation coverage after calibration: " + one_axis_message(r.coverage) + "; " +
                coverage_advice(r.coverage);
    return;
  }
  if (r.coverage.fraction < params.min_coverage) {
    r.status = MagFitStatus::kInsufficientCoverage;
    r.message = "insufficient orientation coverage: " + std::to_string(r.coverage.regions_hit) + " of " +
                std::to_string(kCoverageRegions) + " calibrated field-direction regions seen (" +
                format("%.0f %%, need %.0f %%", 100.0 * r.coverage.fraction, 100.0 * params.min_coverage) + "); " +
                coverage_advice(r.coverage);
    return;
  }
  if (!(r.condition_number <= params.max_condition_number) || !(r.soft_iron_sigma <= params.max_soft_iron_sigma)) {
    r.status = MagFitStatus::kIllConditioned;
    r.message = "fit ill-conditioned: the soft iron is determined only to +-" +
                format("%.2f %% (limit %.2f %%), condition number %.3g", 100.0 * r.soft_iron_sigma,
                       100.0 * params.max_soft_iron_sigma, r.condition_number) +
                "; the orientations seen leave the ellipsoid's shape open (e.g. turns about two "
                "axes only). " +
                coverage_advice(r.coverage);
    return;
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> es(r.soft_iron, Eigen::EigenvaluesOnly);
  const double ratio = es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
  if (!(ratio <= params.max_axis_ratio)) {
    r.status = MagFitStatus::kImplausible;
    r.message = "implausible soft iron: the ellipsoid's axes differ " +
                format("%.2f:1 (limit %.2f:1)", ratio, params.max_axis_ratio) +
                "; the field was probably not constant during the recording (a magnet, a "
                "motor, steel nearby, or a moving vehicle)";
    return;
  }
  r.status = MagFitStatus::kOk;
  r.message.clear();
}

}  // namespace

MagFitResult fit_mag_calibration(std::span<const Vec3> field_uT, const MagFitParams& params) {
  std::vector<Vec3> m;
  m.reserve(field_uT.size());
  for (const Vec3& v : field_uT) {
    if (v.allFinite()) m.push_back(v);
  }
  MagFitResult r;
  r.samples = m.size();
  const std::size_t need = std::max<std::size_t>(params.min_samples, 10);
  if (m.size() < need) {
    r.status = MagFitStatus::kTooFewSamples;
    r.message = "only " + std::to_string(m.size()) + " magnetometer samples; need at least " + std::to_string(need) +
                " spread over all orientations";
    return r;
  }
  if (!enough_coverage_to_fit(m, params, r)) return r;

  // Algebraic fit.
  MagFitResult alg = fit_ellipsoid_algebraic(m);
  if (!alg.ok()) {
    alg.coverage = r.coverage;
    return alg;
  }
  r = alg;
  std::span<const Vec3> kept(m);
  std::vector<Vec3> inliers;

  // Refinement, one pass of outlier rejection, refinement again.
  if (params.refine) {
    r = refine_mag_calibration(kept, alg, params.lm);
    if (!r.ok()) return r;
    if (params.outlier_sigma > 0.0) {
      inliers = inliers_of(m, r, params.outlier_sigma);
      if (inliers.size() < m.size() && inliers.size() >= need) {
        const MagFitResult again = refine_mag_calibration(inliers, r, params.lm);
        if (again.ok()) {
          r = again;
          kept = inliers;
        }
      }
    }
    r.algebraic_residual_uT = alg.residual_uT;
  } else {
    // Uncertainty of the algebraic solution: the normal matrix at it, without iterating.
    LmOptions none = params.lm;
    none.max_iterations = 0;
    const MagFitResult at = refine_mag_calibration(kept, alg, none);
    r.soft_iron_sigma = at.soft_iron_sigma;
    r.hard_iron_sigma_uT = at.hard_iron_sigma_uT;
    r.condition_number = at.condition_number;
  }
  r.samples = m.size();
  r.outliers_rejected = m.size() - kept.size();
  fill_residuals(kept, r);
  judge_fit(kept, params, r);
  return r;
}

// ---- Collector ----------------------------------------------------------------------------------

MagCalibrationCollector::MagCalibrationCollector(const MagCollectorParams& params)
    : params_(params), samples_(std::max<std::size_t>(params.capacity, 16)), region_(samples_.size(), 0) {}

void MagCalibrationCollector::reset() {
  size_ = 0;
  offered_ = 0;
  replace_cursor_ = 0;
  region_count_.fill(0);
  min_uT_.setZero();
  max_uT_.setZero();
  last_kept_uT_.setZero();
  have_reference_ = false;
  reference_centre_uT_.setZero();
  reference_soft_iron_.setIdentity();
}

Vec3 MagCalibrationCollector::reference_centre() const {
  return have_reference_ ? reference_centre_uT_ : Vec3(0.5 * (min_uT_ + max_uT_));
}

void MagCalibrationCollector::set_reference(const Vec3& hard_iron_uT, const Mat3& soft_iron) {
  if (!hard_iron_uT.allFinite() || !soft_iron.allFinite()) return;
  have_reference_ = true;
  reference_centre_uT_ = hard_iron_uT;
  reference_soft_iron_ = soft_iron;
}

bool MagCalibrationCollector::add(const Vec3& field_uT) {
  ++offered_;
  if (!field_uT.allFinite()) return false;
  if (size_ > 0 && (field_uT - last_kept_uT_).norm() < params_.min_step_uT) return false;
  if (size_ == 0) {
    min_uT_ = field_uT;
    max_uT_ = field_uT;
  } else {
    min_uT_ = min_uT_.cwiseMin(field_uT);
    max_uT_ = max_uT_.cwiseMax(field_uT);
  }
  const Mat3 A = have_reference_ ? reference_soft_iron_ : Mat3::Identity();
  const Vec3 v = A * (field_uT - reference_centre());
  const int region = v.squaredNorm() > 0.0 ? coverage_region_of(v) : 0;
  std::size_t slot = size_;
  if (full()) {
    // Keep the buffer balanced over directions: replace a sample of the most crowded region,
    // unless the new sample's region is about as crowded.
    int crowded = 0;
    for (int i = 1; i < kCoverageRegions; ++i) {
      if (region_count_[static_cast<std::size_t>(i)] > region_count_[static_cast<std::size_t>(crowded)]) crowded = i;
    }
    if (region_count_[static_cast<std::size_t>(region)] + 1 >= region_count_[static_cast<std::size_t>(crowded)])
      return false;
    slot = samples_.size();
    for (std::size_t k = 0; k < samples_.size(); ++k) {
      const std::size_t i = (replace_cursor_ + k) % samples_.size();
      if (region_[i] == crowded) {
        slot = i;
        break;
      }
    }
    if (slot == samples_.size()) return false;
    replace_cursor_ = (slot + 1) % samples_.size();
    --region_count_[region_[slot]];
  } else {
    ++size_;
  }
  samples_[slot] = field_uT;
  region_[slot] = static_cast<std::uint8_t>(region);
  ++region_count_[static_cast<std::size_t>(region)];
  last_kept_uT_ = field_uT;
  return true;
}

CoverageReport MagCalibrationCollector::coverage() const {
  return measure_coverage(samples(), reference_centre(), have_reference_ ? reference_soft_iron_ : Mat3::Identity(),
                          params_.fit.min_samples_per_region);
}

bool MagCalibrationCollector::ready() const {
  if (size_ < std::max<std::size_t>(params_.fit.min_samples, 10)) return false;
  const CoverageReport c = coverage();
  return c.fraction >= params_.fit.min_coverage && c.out_of_plane_spread >= params_.fit.min_out_of_plane_spread;
}

double MagCalibrationCollector::progress_percent() const {
  const double need_n = static_cast<double>(std::max<std::size_t>(params_.fit.min_samples, 10));
  const CoverageReport c = coverage();
  const double cov_part = std::min(1.0, c.fraction / std::max(params_.fit.min_coverage, 1e-9));
  const double n_part = std::min(1.0, static_cast<double>(size_) / need_n);
  const double p = 100.0 * (0.75 * cov_part + 0.25 * n_part);
  return ready() ? 100.0 : std::min(p, 99.0);
}

MagFitResult MagCalibrationCollector::fit() const { return fit_mag_calibration(samples(), params_.fit); }

}  // namespace imu::fusion
