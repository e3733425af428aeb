// The in-field quick gyro calibration of section 4.2, done causally: while
// the node rests at the start of a session, average the gyro; at the first
// motion (or when enough rest has been seen) freeze the mean as the bias.
// Until then the running mean is applied, so the output at any time depends
// only on samples up to that time, as on a user's device.
#pragma once

#include <cmath>
#include <cstdint>

#include "mimu/math/quaternion.hpp"

namespace mimu::fusion {

struct StaticGyroBiasParams {
  double max_duration_s = 60.0;  // stop averaging after this much rest (BROAD rests >= 26 s)
  double min_duration_s = 1.0;   // less rest than this: no bias is estimated
  double gyr_threshold = 0.05;   // rad/s: |gyr - mean| above this is motion
  double acc_threshold = 0.5;    // m/s^2: | |a| - mean |a| | above this is motion
  int motion_samples = 3;        // consecutive motion samples that end the rest
};

template <typename T>
class StaticGyroBias {
 public:
  explicit StaticGyroBias(StaticGyroBiasParams p = {}) : p_(p) {}

  void reset() { *this = StaticGyroBias(p_); }

  /// Feeds one sample (dt in s); returns the bias to subtract now.
  math::Vec3<T> update(const math::Vec3<T>& gyr, const math::Vec3<T>& acc, T dt) {
    if (locked_ || !gyr.allFinite() || !acc.allFinite()) return bias();
    const T a_norm = acc.norm();
    if (count_ >= 20) {
      const bool moving = (gyr - mean_gyr()).norm() > T(p_.gyr_threshold) ||
                          std::abs(a_norm - T(acc_norm_sum_ / count_)) > T(p_.acc_threshold);
      motion_run_ = moving ? motion_run_ + 1 : 0;
      if (motion_run_ >= p_.motion_samples) {
        lock();
        return bias();
      }
      if (moving) return bias();
    }
    gyr_sum_ += gyr.template cast<double>();
    acc_norm_sum_ += double(a_norm);
    ++count_;
    rest_s_ += double(dt);
    if (rest_s_ >= p_.max_duration_s) lock();
    return bias();
  }

  /// The bias to apply: the running mean once the rest is long enough.
  math::Vec3<T> bias() const {
    if (rest_s_ < p_.min_duration_s && !locked_) return math::Vec3<T>::Zero();
    if (locked_ && !valid_) return math::Vec3<T>::Zero();
    return mean_gyr();
  }
  bool locked() const { return locked_; }
  bool valid() const { return valid_ || (!locked_ && rest_s_ >= p_.min_duration_s); }
  double rest_duration_s() const { return rest_s_; }

 private:
  math::Vec3<T> mean_gyr() const {
    return count_ > 0 ? math::Vec3<T>((gyr_sum_ / double(count_)).template cast<T>())
                      : math::Vec3<T>::Zero();
  }
  void lock() {
    locked_ = true;
    valid_ = rest_s_ >= p_.min_duration_s;
  }

  StaticGyroBiasParams p_;
  Eigen::Vector3d gyr_sum_ = Eigen::Vector3d::Zero();
  double acc_norm_sum_ = 0;
  std::int64_t count_ = 0;
  double rest_s_ = 0;
  int motion_run_ = 0;
  bool locked_ = false;
  bool valid_ = false;
};

}  // namespace mimu::fusion
