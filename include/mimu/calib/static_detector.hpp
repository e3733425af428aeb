// Static-interval detection for multi-position calibration (Tedaldi, Pretto,
// Menegatti, ICRA 2014): the accelerometer's windowed variance, compared with
// a threshold set by the variance seen during an initial rest, splits a
// recording into static poses and the motions between them.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <vector>

namespace mimu::calib {

struct StaticOptions {
  double initial_rest_s = 3.0;    // the recording starts at rest this long
  double window_s = 0.5;          // variance window, centred on each sample
  double threshold_factor = 4.0;  // static: statistic < factor x the initial rest's
  double min_static_s = 1.0;      // shorter still spans are not poses
  /// Also static only while the window's mean rate differs from the initial
  /// rest's by less than this (rad/s), so a slow steady turn, which leaves the
  /// accelerometer variance low, is not taken for a pose. <= 0: not used.
  double max_rate_rad_s = 0.0175;  // 1 deg/s
};

struct Interval {
  std::size_t begin = 0, end = 0;  // samples [begin, end)
  std::size_t size() const { return end - begin; }
};

struct StaticDetection {
  std::vector<Interval> intervals;  // in time order; the first holds the initial rest
  double init_statistic = 0;        // sqrt(sum of the three axis variances), m/s^2
  double threshold = 0;             // m/s^2
};

/// Finds the static intervals. gyr may be empty (then only the accelerometer
/// decides). Throws std::invalid_argument when the recording is shorter than
/// the initial rest plus one window or the rates are inconsistent, and
/// std::runtime_error (saying when it moves) when the claimed initial rest
/// contains motion: a window inside it with threshold_factor x the rest's
/// median statistic, or a mean rate max_rate_rad_s off the rest's.
StaticDetection detect_static(std::span<const Eigen::Vector3d> acc,
                              std::span<const Eigen::Vector3d> gyr, double rate_hz,
                              const StaticOptions& opt = {});

/// Mean of v over an interval, skipping non-finite rows (magnetometer rows
/// between samples); NaN when none is finite.
Eigen::Vector3d interval_mean(std::span<const Eigen::Vector3d> v, const Interval& iv);

}  // namespace mimu::calib
