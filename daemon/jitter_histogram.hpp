// Percentiles of the sampling period error without storing samples: a fixed histogram with
// 1 us bins up to 1 ms and 100 us bins up to 100 ms, fed by the publisher thread from the
// per-cycle lateness the sampler reports.
#pragma once

#include <array>
#include <cstdint>

namespace imu::daemon {

class JitterHistogram {
 public:
  void add(double lateness_us) {
    if (lateness_us < 0) lateness_us = -lateness_us;
    if (lateness_us > max_us_) max_us_ = lateness_us;
    ++bins_[bin_of(lateness_us)];
    ++count_;
  }
  // Upper edge of the bin holding the p-th quantile (0 < p <= 1); 0 when empty.
  double quantile_us(double p) const {
    if (count_ == 0) return 0.0;
    const auto target = static_cast<std::uint64_t>(p * static_cast<double>(count_) + 0.5);
    std::uint64_t seen = 0;
    for (std::size_t i = 0; i < bins_.size(); ++i) {
      seen += bins_[i];
      if (seen >= target && seen > 0) return upper_edge_us(i) < max_us_ ? upper_edge_us(i) : max_us_;
    }
    return max_us_;
  }
  double max_us() const { return max_us_; }
  std::uint64_t count() const { return count_; }
  void clear() { *this = JitterHistogram{}; }

 private:
  static constexpr std::size_t kFineBins = 1000;   // 0..1 ms by 1 us
  static constexpr std::size_t kCoarseBins = 990;  // 1..100 ms by 100 us
  static std::size_t bin_of(double us) {
    if (us < 1000.0) return static_cast<std::size_t>(us);
    const auto coarse = static_cast<std::size_t>((us - 1000.0) / 100.0);
    return kFineBins + (coarse < kCoarseBins ? coarse : kCoarseBins);
  }
  static double upper_edge_us(std::size_t bin) {
    if (bin < kFineBins) return static_cast<double>(bin + 1);
    return 1000.0 + 100.0 * static_cast<double>(bin - kFineBins + 1);
  }
  std::array<std::uint64_t, kFineBins + kCoarseBins + 1> bins_{};
  std::uint64_t count_ = 0;
  double max_us_ = 0.0;
};

}  // namespace imu::daemon
