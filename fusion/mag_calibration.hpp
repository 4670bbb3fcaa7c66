// Magnetometer hard- and soft-iron calibration.
//
//   m_cal = soft_iron * (m_raw - hard_iron),   |m_cal| = field_norm for every orientation.
//
// Pipeline of fit_mag_calibration():
//  1. Coverage pre-check on directions about the min/max centre: refuses rotations about a
//     single axis (all directions in one plane or cone) and too small a share of the sphere,
//     naming the field directions never seen.
//  2. Algebraic ellipsoid fit (Li & Griffiths 2004, "Least squares ellipsoid specific
//     fitting"): a general quadric by least squares under the constraint 4J - I^2 = 1, which
//     admits only ellipsoids; gives the centre b and shape M with (m-b)^T M (m-b) = 1.
//  3. Levenberg-Marquardt refinement of b and a symmetric L on r_i = |L (m_i - b)| - 1 (an
//     almost geometric residual, free of the algebraic fit's noise bias), one pass of outlier
//     rejection, then again LM on the kept samples.
//  4. Normalisation like MATLAB magcal: soft_iron = R * L is symmetric positive definite with
//     det = 1, so R (field_norm_uT) is the geometric mean of the ellipsoid's semi-axes.
//  5. Quality: residual_uT, coverage of the calibrated directions, parameter uncertainty;
//     refusal with a precise message when the fit is not trustworthy.
//
// A symmetric soft_iron recovers a symmetric distortion exactly; a distortion with a
// rotational part (D = Q P) is recovered only up to Q, which no field-norm fit can see.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fusion/sensor_calibration.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

// ---- Levenberg-Marquardt (shared by the accelerometer and magnetometer fits) ------------

struct LmOptions {
  int max_iterations = 100;
  double initial_lambda = 1e-3;            // Marquardt damping relative to diag(J^T J)
  double relative_cost_tolerance = 1e-12;  // stop when an accepted step gains less than this
  double step_tolerance = 1e-12;           // ... or moves the parameters less than this
};

template <int N>
struct LmOutcome {
  Eigen::Matrix<double, N, 1> x;
  Eigen::Matrix<double, N, N> normal_matrix;  // J^T J at x (for conditioning, covariance)
  double initial_cost = 0.0;                  // sum of squared residuals at the start
  double cost = 0.0;                          // ... at x
  int iterations = 0;
  bool converged = false;
};

// Minimises a sum of squared residuals. `problem(x, JtJ, Jtr)` returns the cost at x and,
// when JtJ and Jtr are not null, fills J^T J and J^T r. Fixed-size Eigen only: no allocation.
template <int N, class Problem>
LmOutcome<N> levenberg_marquardt(const Problem& problem, const Eigen::Matrix<double, N, 1>& x0,
                                 const LmOptions& options = {}) {
  using Vector = Eigen::Matrix<double, N, 1>;
  using Matrix = Eigen::Matrix<double, N, N>;
  LmOutcome<N> out;
  out.x = x0;
  Matrix jtj;
  Vector jtr;
  out.cost = problem(out.x, &jtj, &jtr);
  out.initial_cost = out.cost;
  out.normal_matrix = jtj;
  double lambda = options.initial_lambda;
  for (int it = 0; it < options.max_iterations; ++it) {
    out.iterations = it + 1;
    if (out.cost <= 0.0 || jtr.squaredNorm() == 0.0) {  // exact fit: nothing left to gain
      out.converged = true;
      break;
    }
    Matrix damped = jtj;
    const double diag_floor = 1e-12 * jtj.diagonal().cwiseAbs().maxCoeff();
    damped.diagonal() += lambda * jtj.diagonal().cwiseMax(diag_floor);
    const Vector step = damped.ldlt().solve(-jtr);
    if (!step.allFinite()) {
      lambda *= 10.0;
      continue;
    }
    const Vector x_new = out.x + step;
    Matrix jtj_new;
    Vector jtr_new;
    const double cost_new = problem(x_new, &jtj_new, &jtr_new);
    if (std::isfinite(cost_new) && cost_new < out.cost) {
      const double gain = (out.cost - cost_new) / out.cost;
      out.x = x_new;
      out.cost = cost_new;
      jtj = jtj_new;
      jtr = jtr_new;
      lambda = std::max(lambda * 0.1, 1e-15);
      if (gain < options.relative_cost_tolerance ||
          step.norm() < options.step_tolerance * (out.x.norm() + options.step_tolerance)) {
        out.converged = true;
        break;
      }
    } else {
      lambda *= 10.0;
      if (lambda > 1e12) {  // no descent left at any damping: a minimum to working precision
        out.converged = true;
        break;
      }
    }
  }
  out.normal_matrix = jtj;
  return out;
}

// ---- Orientation coverage ------------------------------------------------------------------

// The sphere of field directions (sensor axes) is split into the Voronoi cells of the 12
// vertices and 20 face centres of an icosahedron: 32 nearly equal regions of ~0.39 sr
// (about 21 deg in radius).
inline constexpr int kCoverageRegions = 32;
using RegionMask = std::uint32_t;  // bit i: region i

Vec3 coverage_region_direction(int region);     // unit vector, sensor axes
int coverage_region_of(const Vec3& direction);  // any non-zero vector

// Names a direction for an operator: the nearest axis and the tilt away from it, e.g. "+z",
// "+x 37 deg towards -y+z".
std::string describe_direction(const Vec3& direction);

struct CoverageReport {
  std::array<std::int32_t, kCoverageRegions> samples_per_region{};
  RegionMask hit_mask = 0;  // regions with at least min_samples_per_region samples
  int regions_hit = 0;
  double fraction = 0.0;  // regions_hit / kCoverageRegions
  // Spread of the unit directions out of their best plane: sqrt of the smallest eigenvalue
  // of their covariance. 0 for a turn about one axis (a plane or a cone of directions),
  // 1/sqrt(3) = 0.577 for the whole sphere.
  double out_of_plane_spread = 0.0;
  Vec3 thinnest_axis = Vec3::UnitZ();  // normal of that plane: the axis the board turned about
  std::size_t samples = 0;
};

// Coverage of the directions soft_iron * (m - centre). Allocation-free.
CoverageReport measure_coverage(std::span<const Vec3> field_uT, const Vec3& centre_uT, const Mat3& soft_iron,
                                int min_samples_per_region = 3);

// "+z; +z 32 deg towards +y; ..." for every region not hit.
std::string describe_missing_regions(const CoverageReport& coverage);

// ---- The fit -------------------------------------------------------------------------------

struct MagFitParams {
  std::size_t min_samples = 150;
  double min_coverage = 0.5;       // share of the 32 regions that must be hit
  int min_samples_per_region = 3;  // a region counts as hit with this many samples
  // A turn about one axis leaves the directions in a plane or cone (spread ~ noise/field);
  // three turns about orthogonal axes give ~0.4, a full tumble 0.577.
  double min_out_of_plane_spread = 0.2;
  bool refine = true;          // run Levenberg-Marquardt after the algebraic fit
  double outlier_sigma = 5.0;  // drop samples beyond this many robust sigmas (0: off)
  // Refuse a soft iron whose ellipsoid is more elongated than this: board iron distorts by
  // tens of percent, a 2:1 ellipsoid means the data are not a rotating constant field.
  double max_axis_ratio = 2.0;
  // Refuse when the one-sigma uncertainty of any soft-iron entry exceeds this (the data
  // leave a shape direction undetermined, e.g. two rings only) ...
  double max_soft_iron_sigma = 0.01;
  // ... or when the normal matrix of the refinement is this ill-conditioned.
  double max_condition_number = 1e8;
  LmOptions lm{};
};

enum class MagFitStatus {
  kOk,
  kTooFewSamples,
  kInsufficientCoverage,  // too small a share of the sphere, or one rotation axis only
  kNotAnEllipsoid,        // the best quadric is not an ellipsoid
  kIllConditioned,        // some parameter is not determined by the data
  kImplausible,           // an ellipsoid, but too elongated to be iron distortion
};
const char* to_string(MagFitStatus status);

struct MagFitResult {
  MagFitStatus status = MagFitStatus::kTooFewSamples;
  std::string message;  // empty when ok; otherwise what is wrong and what to do

  Vec3 hard_iron_uT = Vec3::Zero();
  Mat3 soft_iron = Mat3::Identity();  // symmetric positive definite, det = 1
  double field_norm_uT = 0.0;         // R: |m_cal| on the fitted sphere

  double residual_uT = 0.0;  // RMS of |m_cal| - R over the samples kept
  double max_abs_residual_uT = 0.0;
  double algebraic_residual_uT = 0.0;  // same figure for the algebraic fit alone
  double soft_iron_sigma = 0.0;        // largest one-sigma uncertainty of a soft-iron entry
  double hard_iron_sigma_uT = 0.0;     // largest one-sigma uncertainty of a hard-iron axis
  double condition_number = 0.0;       // of the refinement's normal matrix
  CoverageReport coverage;             // of the calibrated directions
  std::size_t samples = 0;             // given
  std::size_t outliers_rejected = 0;
  int lm_iterations = 0;
  bool lm_converged = false;

  bool ok() const { return status == MagFitStatus::kOk; }
  // Writes hard_iron_uT and soft_iron into a sensor's calibration (the other terms unchanged).
  void apply_to(SensorCalibration& calibration) const {
    calibration.hard_iron_uT = hard_iron_uT;
    calibration.soft_iron = soft_iron;
  }
};

// Stage 2 alone: the algebraic fit, normalised like magcal. status is kOk, kTooFewSamples
// or kNotAnEllipsoid; coverage and uncertainty are not evaluated.
MagFitResult fit_ellipsoid_algebraic(std::span<const Vec3> field_uT);

// Stage 3 alone: LM from `initial` (hard_iron_uT, soft_iron) on all samples, no rejection.
MagFitResult refine_mag_calibration(std::span<const Vec3> field_uT, const MagFitResult& initial,
                                    const LmOptions& options = {});

// The whole pipeline (allocates; not for the per-sample path).
MagFitResult fit_mag_calibration(std::span<const Vec3> field_uT, const MagFitParams& params = {});

// ---- Incremental collector for the guided calibration ---------------------------------------

struct MagCollectorParams {
  std::size_t capacity = 4000;  // samples kept; allocated once, in the constructor
  // A sample closer than this to the last one kept adds nothing but weight on one spot: a
  // board left still would otherwise fill the buffer.
  double min_step_uT = 1.0;
  MagFitParams fit{};
};

class MagCalibrationCollector {
 public:
  explicit MagCalibrationCollector(const MagCollectorParams& params = {});

  // Per sample, allocation-free, O(1) except when the buffer is full, when a sample from the
  // most crowded region may be replaced (O(capacity) scan). Returns true if it was kept.
  bool add(const Vec3& field_uT);
  bool add(const ImuSample& sample) { return sample.has_mag && add(sample.field_uT); }

  // Coverage of what has been kept, about the reference centre: the last fit given to
  // set_reference(), else the middle of the per-axis min and max. O(size), allocation-free.
  CoverageReport coverage() const;
  // 0-100: three quarters coverage (against min_coverage), one quarter sample count; 100
  // only when ready().
  double progress_percent() const;
  bool ready() const;  // enough samples, coverage and out-of-plane spread for a fit
  MagFitResult fit() const;

  // A better centre and soft iron for coverage() (e.g. from an intermediate fit()).
  void set_reference(const Vec3& hard_iron_uT, const Mat3& soft_iron);

  std::span<const Vec3> samples() const { return {samples_.data(), size_}; }
  std::size_t size() const { return size_; }
  std::size_t capacity() const { return samples_.size(); }
  bool full() const { return size_ == samples_.size(); }
  std::size_t offered() const { return offered_; }  // samples given to add()
  void reset();

 private:
  Vec3 reference_centre() const;

  MagCollectorParams params_;
  std::vector<Vec3> samples_;         // capacity fixed at construction
  std::vector<std::uint8_t> region_;  // region of each kept sample when it was kept
  std::array<std::int32_t, kCoverageRegions> region_count_{};
  std::size_t size_ = 0;
  std::size_t offered_ = 0;
  std::size_t replace_cursor_ = 0;
  Vec3 min_uT_ = Vec3::Zero();
  Vec3 max_uT_ = Vec3::Zero();
  Vec3 last_kept_uT_ = Vec3::Zero();
  bool have_reference_ = false;
  Vec3 reference_centre_uT_ = Vec3::Zero();
  Mat3 reference_soft_iron_ = Mat3::Identity();
};

}  // namespace imu::fusion
