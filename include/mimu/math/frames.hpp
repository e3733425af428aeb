// Earth-frame conventions. The filters work in ENU (x east, y north, z up);
// other frames are produced at the output by one constant rotation, so the
// same filter serves every convention.
#pragma once

#include <optional>
#include <string_view>

#include "mimu/math/quaternion.hpp"

namespace mimu::math {

enum class EarthFrame { kEnu, kNed, kNwu };

/// Parses "enu", "ned" or "nwu" (lower case); nullopt otherwise.
inline std::optional<EarthFrame> parse_earth_frame(std::string_view s) {
  if (s == "enu") return EarthFrame::kEnu;
  if (s == "ned") return EarthFrame::kNed;
  if (s == "nwu") return EarthFrame::kNwu;
  return std::nullopt;
}

inline const char* earth_frame_name(EarthFrame f) {
  switch (f) {
    case EarthFrame::kEnu:
      return "enu";
    case EarthFrame::kNed:
      return "ned";
    case EarthFrame::kNwu:
      return "nwu";
  }
  return "?";
}

/// Unit quaternion that rotates ENU coordinates into frame f's coordinates.
template <typename T>
Quat<T> enu_to_frame(EarthFrame f) {
  const T h = T(std::sqrt(0.5));
  switch (f) {
    case EarthFrame::kEnu:
      return identity_quat<T>();
    // NED = (y, x, -z) of ENU: 180 degrees about (1, 1, 0)/sqrt(2).
    case EarthFrame::kNed:
      return Quat<T>(T(0), h, h, T(0));
    // NWU = (y, -x, z) of ENU: -90 degrees about z.
    case EarthFrame::kNwu:
      return Quat<T>(h, T(0), T(0), -h);
  }
  return identity_quat<T>();
}

/// Orientation relative to ENU re-expressed relative to frame f.
template <typename T>
Quat<T> express_in_frame(const Quat<T>& q_enu, EarthFrame f) {
  return quat_multiply(enu_to_frame<T>(f), q_enu);
}

}  // namespace mimu::math
