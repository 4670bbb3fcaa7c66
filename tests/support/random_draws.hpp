// Several random draws into one value, in a fixed order. The order in which a constructor's
// arguments are evaluated is unspecified in C++ (GCC evaluates them last to first, clang first
// to last), so `Vec3(n(rng), n(rng), n(rng))` gives each compiler another noise realisation,
// and a statistical bound that holds for one realisation may not hold for the other (the
// ASan+UBSan suite is built with clang). These draw the last component first, as GCC did when
// the suite's bounds were set, so every compiler sees the same numbers.
#pragma once

#include "fusion/types.hpp"

namespace imu::test {

template <class Dist, class Rng>
fusion::Vec3 draw_vec3(Dist& dist, Rng& rng) {
  const double z = dist(rng);
  const double y = dist(rng);
  const double x = dist(rng);
  return {x, y, z};
}

// Eigen's Quaternion(w, x, y, z), drawn z, y, x, w; not normalised.
template <class Dist, class Rng>
fusion::Quat draw_quat(Dist& dist, Rng& rng) {
  const double z = dist(rng);
  const double y = dist(rng);
  const double x = dist(rng);
  const double w = dist(rng);
  return fusion::Quat(w, x, y, z);
}

}  // namespace imu::test
