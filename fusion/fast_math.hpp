// Replacements for libm on the filter's per-sample path, each exact to rounding in the range
// where it is used (tests/fusion/fast_math_test.cpp holds them to libm: 2 ulp, or 4.5e-16 near zero): the
// updates run at the sensor rate, and sincos, sqrt, division and atan2 were the dearest
// instructions of a sample.
#pragma once

#include <cmath>

#include "fusion/rotation.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

// Exp map of a rotation vector to a unit quaternion. Below 0.1 rad (every gyro step and
// every correction in practice) the Taylor series of cos(a/2) and sin(a/2)/a in a² up to a⁸
// is exact to rounding (the first omitted term is < 3e-20 relative) and costs a few
// multiplies instead of a sqrt, a division and sincos; it also needs no division by a tiny angle.
inline Quat quat_exp(const Vec3& v) {
  const double a2 = v.squaredNorm();
  if (a2 < 1e-2) {
    const double c =
        1.0 - a2 * (1.0 / 8.0) * (1.0 - a2 * (1.0 / 48.0) * (1.0 - a2 * (1.0 / 120.0) * (1.0 - a2 * (1.0 / 224.0))));
    const double s =
        0.5 *
        (1.0 - a2 * (1.0 / 24.0) * (1.0 - a2 * (1.0 / 80.0) * (1.0 - a2 * (1.0 / 168.0) * (1.0 - a2 * (1.0 / 288.0)))));
    return Quat(c, s * v.x(), s * v.y(), s * v.z());
  }
  const double a = std::sqrt(a2);
  const double s = std::sin(0.5 * a) / a;
  return Quat(std::cos(0.5 * a), s * v.x(), s * v.y(), s * v.z());
}

// The product of two unit quaternions is unit to rounding: one Newton step of 1/sqrt(|q|²)
// about 1 brings it back exactly as far as normalized() would (the step's own error is
// 3/8 (|q|² − 1)², far below rounding), without a square root and a division on the chain
// from one sample to the next.
inline Quat renormalized(const Quat& q) {
  const double scale = 1.5 - 0.5 * q.squaredNorm();
  return Quat(scale * q.w(), scale * q.x(), scale * q.y(), scale * q.z());
}

// atan2(y, x) in (−π, π]. Innovations are small: for |y| < x/10 the odd series of atan in
// t = y/x up to t¹⁵ is exact to rounding (the first omitted term is < 1e-17 relative) and
// costs one division and a few multiplies instead of a libm atan2.
inline double atan2_near_zero(double y, double x) {
  if (x > 0.0 && std::abs(y) < 0.1 * x) {
    const double t = y / x;
    const double t2 = t * t;
    return t * (1.0 - t2 * (1.0 / 3.0 -
                            t2 * (1.0 / 5.0 -
                                  t2 * (1.0 / 7.0 - t2 * (1.0 / 9.0 - t2 * (1.0 / 11.0 -
                                                                            t2 * (1.0 / 13.0 - t2 * (1.0 / 15.0))))))));
  }
  return std::atan2(y, x);
}

// atan2(y, x) for x ≥ 0 (the field's dip: y its downward part, x its horizontal one), which
// libm's atan2 makes the dearest call of a sample. With t = min(|y|, x) / max(|y|, x) in
// [0, 1] and c the nearest multiple of 1/8, atan t = atan c + atan s with
// s = (t − c) / (1 + t·c), |s| ≤ 1/16, where the odd series to s¹³ is exact to rounding (the
// first term left out is below 1e-19).
inline double atan2_nonnegative_x(double y, double x) {
  static constexpr double kAtanEighths[9] = {0.0,
                                             0.12435499454676144,
                                             0.24497866312686414,
                                             0.35877067027057225,
                                             0.4636476090008061,
                                             0.5585993153435624,
                                             0.6435011087932844,
                                             0.7188299996216245,
                                             0.7853981633974483};  // atan(j/8)
  const double ay = std::abs(y);
  if (!(ay > 0.0)) return ay == 0.0 ? std::copysign(0.0, y) : std::atan2(y, x);  // 0, or NaN as libm
  if (!(x >= 0.0) || !std::isfinite(x) || !std::isfinite(ay)) return std::atan2(y, x);
  const bool steep = ay > x;
  const double t = steep ? x / ay : ay / x;
  const int j = static_cast<int>(8.0 * t + 0.5);
  const double c = 0.125 * j;
  const double sr = (t - c) / (1.0 + t * c);
  const double u = sr * sr;
  const double u2 = u * u;
  // s·(1 − u/3 + u²/5 − u³/7 + u⁴/9 − u⁵/11 + u⁶/13), grouped (Estrin) for a short dependency chain.
  const double series =
      sr * ((1.0 - u * (1.0 / 3.0)) +
            u2 * ((1.0 / 5.0 - u * (1.0 / 7.0)) + u2 * ((1.0 / 9.0 - u * (1.0 / 11.0)) + u2 * (1.0 / 13.0))));
  const double a = kAtanEighths[j] + series;
  return std::copysign(steep ? 0.5 * kPi - a : a, y);
}

}  // namespace imu::fusion
