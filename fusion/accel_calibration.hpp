// Accelerometer bias, scale and misalignment from static poses.
//
//   a_cal = C (a_raw - b)      C = accel_correction (scale and misalignment), b = bias
//
// The operator rests the board on each of its six faces (+x, -x, +y, -y, +z, -z up) and,
// optionally, in any further tilted orientations. AccelPoseCollector cuts a stream into still
// poses (StillnessDetector blocks of consistent direction) and says which faces are missing.
// fit_accel_calibration() then minimises, by Levenberg-Marquardt over the 12 numbers of b and
// C,
//   sum_i (|C(a_i - b)| - g)^2 / s_i^2  +  sum_faces |C(a_i - b) - g u_i|^2 / s_f^2
// The first term is the usual norm condition |A(a - b)| = g: precise (s_i is the noise of a
// pose mean, ~0.005 m/s^2), but blind to any rotation of C and, from six faces alone, to
// non-orthogonality (it sees a pose's misalignment only at second order). The second term
// gives those: on a face the specific force is g along that face's axis u_i, known to the
// accuracy s_f = g sin(face_alignment_deg) with which the board rests square on a face.
// Misalignment is thus measured relative to the board's faces. Initial guess: the linear
// least-squares six-position solution of the face terms alone.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>

#include "fusion/gyro_bias_calibration.hpp"
#include "fusion/mag_calibration.hpp"  // LmOptions, levenberg_marquardt
#include "fusion/sensor_calibration.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

// Faces by the sensor axis that points up (reads +g): 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z.
inline constexpr int kAccelFaces = 6;
using FaceMask = std::uint8_t;  // bit f: face f
inline constexpr FaceMask kAllFaces = 0x3F;

Vec3 face_up_axis(int face);             // unit vector in sensor axes
const char* face_name(int face);         // "+x up"
const char* face_instruction(int face);  // how to put the board in that pose
// The face `accel_mps2` rests on, or -1 when it is further than tolerance_deg from every axis.
int face_of(const Vec3& accel_mps2, double tolerance_deg);
// "-y up (stand the board on its +y edge); +z up (lay it flat, components up)" for each
// face not in `seen`; "(none)" when all are there.
std::string describe_missing_faces(FaceMask seen);

struct StaticPose {
  Vec3 accel_mean_mps2 = Vec3::Zero();  // raw, sensor axes
  Vec3 accel_std_mps2 = Vec3::Zero();   // spread of the samples, per axis
  std::int64_t samples = 0;
  int face = -1;  // face_of(mean), -1 for a tilted pose
};

struct AccelCalibrationParams {
  StillnessParams still;
  // 1 s still at 100 Hz per pose: the pose mean then carries 0.077/sqrt(100) = 0.008 m/s^2
  // of noise, well under the 0.1 % of g that the scale is wanted to.
  std::int64_t min_pose_samples = 100;
  // Consecutive still blocks whose mean directions differ by less than this are one pose.
  double pose_merge_deg = 2.0;
  // A pose within this of an axis counts as that face (scale and bias errors tilt the raw
  // reading by ~2 deg at most; a board resting on an edge is within a few degrees).
  double face_tolerance_deg = 15.0;
  // Poses closer than this count as one orientation when counting distinct ones.
  double distinct_deg = 10.0;
  // One sigma of how squarely the board rests on a face, per tilt axis. Sets the weight of the
  // direction term and bounds how well misalignment can be known.
  double face_alignment_deg = 0.5;
  // Floor of a pose mean's norm noise: nonlinearity and temperature are not white noise.
  double norm_noise_floor_mps2 = 0.003;
  double gravity_mps2 = kStandardGravity_mps2;
  // Refuse when the calibrated norms still scatter by more than this RMS: a pose that was not
  // static, or a mistyped gravity.
  double max_residual_mps2 = 0.1;
  // ... or when any single pose is off by more than this (one pose taken while moving),
  double max_pose_residual_mps2 = 0.25;
  // ... or when the calibrated faces lean from their axes by more than this RMS: poses that
  // the norm condition could only reconcile by bending C away from the faces.
  double max_face_residual_deg = 1.5;
  int min_distinct_orientations = 6;
  LmOptions lm{};
};

class AccelPoseCollector {
 public:
  static constexpr int kMaxPoses = 48;

  struct State {
    StillnessDetector::State detector;
    SampleStatistics current;  // the pose being held
    bool holding = false;
    std::array<StaticPose, kMaxPoses> poses{};
    int pose_count = 0;
    bool overflow = false;  // a pose was dropped because the table was full
  };

  explicit AccelPoseCollector(const AccelCalibrationParams& params = {});

  void add(const ImuSample& sample);  // allocation-free
  void finish();                      // end of a recording: keep the pose being held

  std::span<const StaticPose> poses() const {
    return {state_.poses.data(), static_cast<std::size_t>(state_.pose_count)};
  }
  FaceMask faces_seen() const;
  FaceMask faces_missing() const { return static_cast<FaceMask>(kAllFaces & ~faces_seen()); }
  int distinct_orientations() const;
  bool holding_pose() const { return state_.holding; }
  bool overflow() const { return state_.overflow; }
  double progress() const;  // 0..1: faces seen / 6

  const State& state() const { return state_; }
  void restore(const State& state);
  void reset();

 private:
  void close_pose();

  AccelCalibrationParams params_;
  StillnessDetector detector_;
  State state_;
};

// Counts poses more than distinct_deg apart (greedy clustering by direction).
int count_distinct_orientations(std::span<const StaticPose> poses, double distinct_deg);

enum class AccelFitStatus {
  kOk,
  kTooFewOrientations,
  kMissingFaces,
  kIllConditioned,
  kResidualTooLarge,
};
const char* to_string(AccelFitStatus status);

struct AccelFitResult {
  AccelFitStatus status = AccelFitStatus::kTooFewOrientations;
  std::string message;  // empty when ok; otherwise what is missing or wrong

  Vec3 bias_mps2 = Vec3::Zero();
  Mat3 correction = Mat3::Identity();

  double residual_mps2 = 0.0;  // RMS over the poses of |a_cal| - g
  double max_abs_residual_mps2 = 0.0;
  int worst_pose = -1;             // index (into the poses given) of the largest |residual|
  double face_residual_deg = 0.0;  // RMS angle between calibrated faces and their axes
  double condition_number = 0.0;
  int poses = 0;
  int distinct_orientations = 0;
  FaceMask faces_seen = 0;
  int lm_iterations = 0;
  bool lm_converged = false;

  bool ok() const { return status == AccelFitStatus::kOk; }
  void apply_to(SensorCalibration& calibration) const {
    calibration.accel_bias_mps2 = bias_mps2;
    calibration.accel_correction = correction;
  }
};

AccelFitResult fit_accel_calibration(std::span<const StaticPose> poses, const AccelCalibrationParams& params = {});

}  // namespace imu::fusion
