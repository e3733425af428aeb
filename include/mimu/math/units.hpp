// Units every layer uses: degrees and radians, standard gravity, angle
// wrapping. One definition each, so that no file carries its own (and a
// 180/pi never stands in for a pi/180). Header-only and allocation-free: the
// node firmware builds it.
#pragma once

#include <cmath>
#include <numbers>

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

}  // namespace mimu::math
