// Percentiles of a sample, one definition for the evaluation, the
// experiments, the benchmarks and the tools.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace mimu::math {

/// The p-quantile (0 <= p <= 1) of the finite values of v, linearly
/// interpolated between order statistics; NaN when none is finite.
inline double percentile(std::vector<double> v, double p) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(p, 0.0, 1.0) * static_cast<double>(v.size() - 1);
  const auto i = static_cast<std::size_t>(pos);
  const double u = pos - static_cast<double>(i);
  return i + 1 < v.size() ? (1 - u) * v[i] + u * v[i + 1] : v[i];
}

}  // namespace mimu::math
