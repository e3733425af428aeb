// Orientation from one accelerometer and one magnetometer reading (a TRIAD
// solution): the start the filters use by default instead of the identity.
#pragma once

#include "mimu/math/quaternion.hpp"

namespace mimu::fusion {

/// Orientation (sensor relative to ENU) that makes acc point up and puts the
/// horizontal part of mag on north. Returns false (and leaves q alone) when
/// acc or mag is zero or the two are parallel.
template <typename T>
bool orientation_from_acc_mag(const math::Vec3<T>& acc, const math::Vec3<T>& mag,
                              math::Quat<T>& q) {
  const T an = acc.norm();
  if (!(an > T(0))) return false;
  const math::Vec3<T> up = acc / an;
  math::Vec3<T> east = mag.cross(up);  // north x up = east
  const T en = east.norm();
  if (!(en > T(1e-9) * (mag.norm() + T(1e-30)))) return false;
  east /= en;
  const math::Vec3<T> north = up.cross(east);
  math::Mat3<T> c;  // rows: earth axes in sensor coordinates, so v_E = c v_S
  c.row(0) = east.transpose();
  c.row(1) = north.transpose();
  c.row(2) = up.transpose();
  q = math::quat_from_rotation_matrix(c);
  return true;
}

/// Orientation that makes acc point up with zero yaw (6D start).
template <typename T>
bool orientation_from_acc(const math::Vec3<T>& acc, math::Quat<T>& q) {
  const T an = acc.norm();
  if (!(an > T(0))) return false;
  const math::Vec3<T> up = acc / an;
  // Shortest rotation taking up (sensor coordinates) onto the earth's z.
  const math::Vec3<T> ez(T(0), T(0), T(1));
  const T d = up.dot(ez);
  math::Vec3<T> axis = up.cross(ez);
  if (axis.norm() < T(1e-9)) {
    q = d > 0 ? math::identity_quat<T>() : math::Quat<T>(T(0), T(1), T(0), T(0));
    return true;
  }
  q = math::quat_normalized(math::Quat<T>(T(1) + d, axis[0], axis[1], axis[2]));
  return true;
}

}  // namespace mimu::fusion
