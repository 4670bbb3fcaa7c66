// Small, fast, platform-independent random numbers for the simulated board. The standard
// library's distributions are implementation-defined, so a seed would give different runs on
// different toolchains; these give the same bits everywhere. No allocation, no locking.
#pragma once

#include <cmath>
#include <cstdint>

#include "fusion/types.hpp"

namespace imu::hal::sim {

// SplitMix64 step: expands one 64-bit seed into well-mixed words (used for seeding only).
inline constexpr std::uint64_t splitmix64(std::uint64_t& state) {
  state += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = state;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31U);
}

// An independent stream seed for one consumer (`stream`: a sensor index, a segment number,
// a purpose tag) so that adding draws to one stream never shifts another.
inline constexpr std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t s = seed ^ (0xD1B54A32D192ED03ULL * (stream + 1U));
  splitmix64(s);
  return splitmix64(s);
}

// xoshiro256** (Blackman & Vigna): 256-bit state, period 2^256-1, passes BigCrush.
class Rng {
 public:
  explicit Rng(std::uint64_t seed = 1) { reseed(seed); }

  void reseed(std::uint64_t seed) {
    std::uint64_t sm = seed;
    for (auto& word : s_) word = splitmix64(sm);
    has_spare_ = false;
  }

  std::uint64_t next_u64() {
    const std::uint64_t result = rotl(s_[1] * 5U, 7) * 9U;
    const std::uint64_t t = s_[1] << 17U;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1), 53 random bits.
  double uniform() { return static_cast<double>(next_u64() >> 11U) * 0x1.0p-53; }
  // Uniform in [-half_width, +half_width).
  double symmetric(double half_width) { return half_width * (2.0 * uniform() - 1.0); }
  // Uniform integer in [lo, hi] (hi >= lo); the tiny modulo bias is irrelevant here.
  int integer(int lo, int hi) {
    const auto span = static_cast<std::uint64_t>(hi - lo) + 1U;
    return lo + static_cast<int>(next_u64() % span);
  }

  // Standard normal by Box-Muller; the second value of each pair is kept for the next call.
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform();  // (0, 1]: log stays finite
    const double u2 = uniform();
    const double radius = std::sqrt(-2.0 * std::log(u1));
    constexpr double kTwoPi = 6.283185307179586476925;
    spare_ = radius * std::sin(kTwoPi * u2);
    has_spare_ = true;
    return radius * std::cos(kTwoPi * u2);
  }

  fusion::Vec3 normal3() {
    const double x = normal();
    const double y = normal();
    const double z = normal();
    return {x, y, z};
  }
  fusion::Vec3 symmetric3(double half_width) {
    const double x = symmetric(half_width);
    const double y = symmetric(half_width);
    const double z = symmetric(half_width);
    return {x, y, z};
  }
  // Uniformly distributed direction on the unit sphere.
  fusion::Vec3 unit3() {
    for (int attempt = 0; attempt < 8; ++attempt) {
      const fusion::Vec3 v = normal3();
      const double n = v.norm();
      if (n > 1e-9) return v / n;
    }
    return fusion::Vec3::UnitX();  // unreachable in practice
  }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) {
    return (x << static_cast<unsigned>(k)) | (x >> static_cast<unsigned>(64 - k));
  }
  std::uint64_t s_[4]{};
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace imu::hal::sim
