// Units and the small numeric helpers every layer uses: degrees and radians,
// standard gravity, angle wrapping, percentiles of a sample. One definition
// each, so that no file carries its own (and a 180/pi never stands in for a
// pi/180).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <vector>

namespace mimu::math {

/// Degrees per radian: `angle_rad * kDegPerRad` is the angle in degrees.
inline constexpr double kDegPerRad = 180.0 / std::numbers::pi;
/// Radians per degree: `angle_deg * kRadPerDeg` is the angle in radians.
inline constexpr double kRadPerDeg = std::numbers::pi / 180.0;

template <typename T>
constexpr T deg_to_rad(T deg) {
  return deg * T(kRadPerDeg);
}
template <typename T>
constexpr T rad_to_deg(T rad) {
  return rad * T(kDegPerRad);
}

/// Standard gravity (CGPM 1901), the g of sensor datasheets, in m/s^2.
inline constexpr double kStandardGravity = 9.80665;

/// Wraps an angle in radians to (-pi, pi].
template <typename T>
T wrap_angle(T a) {
  const T two_pi = T(2) * std::numbers::pi_v<T>;
  a = std::fmod(a + std::numbers::pi_v<T>, two_pi);
  if (a <= T(0)) a += two_pi;
  return a - std::numbers::pi_v<T>;
}

/// Wraps an angle in degrees to (-180, 180].
template <typename T>
T wrap_angle_deg(T a) {
  return rad_to_deg(wrap_angle(deg_to_rad(a)));
}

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
