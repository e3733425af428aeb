// A small exact motion generator for the filter tests: a known orientation
// trajectory, with the gyro, accelerometer and magnetometer readings it
// produces (noise-free unless noise is asked for).
#pragma once

#include <cmath>
#include <random>
#include <vector>

#include "mimu/fusion/sample.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::testing {

using Vec3d = Eigen::Vector3d;
using Quatd = Eigen::Vector4d;

struct TruthSample {
  fusion::ImuSample<double> sample;
  Quatd q;  // true orientation, sensor relative to ENU
};

/// Earth field of Berlin-like dip (about 67 degrees), in uT, ENU.
inline Vec3d earth_field() {
  return Vec3d(0.0, 19.0, -45.0);
}

/// Rotation at a body rate omega(t) (rad/s, sensor frame), integrated exactly
/// per step (constant rate within a step), sampled at `rate_hz`.
template <typename RateFn>
std::vector<TruthSample> simulate(const Quatd& q0, RateFn omega, double duration_s, double rate_hz,
                                  double gyr_noise = 0.0, double mag_noise = 0.0,
                                  unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double dt = 1.0 / rate_hz;
  const auto n = static_cast<std::size_t>(duration_s * rate_hz);
  std::vector<TruthSample> out(n);
  Quatd q = q0;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) * dt;
    // Rate held over [t - dt, t]; the sample carries the rate at t.
    const Vec3d w = omega(t);
    if (i > 0)
      q = math::quat_normalized<double>(math::quat_multiply<double>(
          q, math::quat_from_rotation_vector<double>(Vec3d(0.5 * (w + omega(t - dt)) * dt))));
    TruthSample& ts = out[i];
    ts.q = q;
    ts.sample.t_ns = static_cast<std::int64_t>(std::llround(t * 1e9));
    ts.sample.gyr = w + gyr_noise * Vec3d(n01(rng), n01(rng), n01(rng));
    ts.sample.acc = math::rotate_inverse<double>(q, Vec3d(0, 0, 9.81));
    ts.sample.mag = math::rotate_inverse<double>(q, earth_field()) +
                    mag_noise * Vec3d(n01(rng), n01(rng), n01(rng));
    ts.sample.has_mag = true;
  }
  return out;
}

/// The same sample in another scalar type (for the float builds).
template <typename T>
fusion::ImuSample<T> cast_sample(const fusion::ImuSample<double>& s) {
  fusion::ImuSample<T> o;
  o.t_ns = s.t_ns;
  o.gyr = s.gyr.cast<T>();
  o.acc = s.acc.cast<T>();
  o.mag = s.mag.cast<T>();
  o.has_mag = s.has_mag;
  return o;
}

}  // namespace mimu::testing
