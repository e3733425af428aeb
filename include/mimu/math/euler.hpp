// ZXY Euler angles, the paper's yaw/pitch/roll order (section 6.2, Table 2).
//
// C(q) = Rz(yaw) * Rx(pitch) * Ry(roll): yaw about the earth's vertical z,
// then pitch about the once-rotated x axis, then roll about the twice-rotated
// y axis. Pitch lies in [-90, 90] degrees; at |pitch| = 90 degrees yaw and roll
// are not separable (gimbal lock) and we put all of it into yaw.
#pragma once

#include <algorithm>
#include <cmath>

#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::math {

template <typename T>
struct EulerZxy {
  T yaw{0};    // rad, about z
  T pitch{0};  // rad, about x
  T roll{0};   // rad, about y
};

template <typename T>
EulerZxy<T> euler_zxy_from_quat(const Quat<T>& q) {
  const Mat3<T> c = rotation_matrix(quat_normalized(q));
  EulerZxy<T> e;
  const T s = std::clamp(c(2, 1), T(-1), T(1));
  e.pitch = std::asin(s);
  if (std::abs(s) > T(1) - T(1e-9)) {
    e.roll = T(0);
    e.yaw = std::atan2(c(1, 0), c(0, 0));
  } else {
    e.roll = std::atan2(-c(2, 0), c(2, 2));
    e.yaw = std::atan2(-c(0, 1), c(1, 1));
  }
  return e;
}

template <typename T>
Quat<T> quat_from_euler_zxy(const EulerZxy<T>& e) {
  const Quat<T> qz(std::cos(e.yaw / T(2)), T(0), T(0), std::sin(e.yaw / T(2)));
  const Quat<T> qx(std::cos(e.pitch / T(2)), std::sin(e.pitch / T(2)), T(0), T(0));
  const Quat<T> qy(std::cos(e.roll / T(2)), T(0), std::sin(e.roll / T(2)), T(0));
  return quat_multiply(quat_multiply(qz, qx), qy);
}

}  // namespace mimu::math
