// In-field magnetometer calibration (paper section 4.2, its [9]): an
// ellipsoid fit gives soft iron S^m and hard iron b_m of Eq. 3 up to a
// rotation; the rotation that keeps the angle between the field and gravity
// (the dip) constant over the static poses then aligns the magnetometer axes
// to the accelerometer's (calibrated) axes, so Eq. 6 lands in the same frame
// as Eq. 5.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "mimu/calib/least_squares.hpp"
#include "mimu/calib/static_detector.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::calib {

struct MagCalOptions {
  /// Local field norm (uT) the calibrated readings should have; <= 0: keep
  /// the ellipsoid's volume (the geometric mean of its semi-axes), since an
  /// orientation filter needs only the field's direction.
  double field_ut = 0;
  StaticOptions detection;
  std::size_t max_fit_samples = 20000;  // the geometric refinement uses at most this many
  LmOptions lm;
};

struct NormSpread {
  double mean = 0, std = 0, min = 0, max = 0;  // of |m|, uT
};

struct MagCalResult {
  sensor::AxisCalibration calibration;                              // S^m = (R K)^-1, b_m
  Eigen::Matrix3d soft_iron_inverse = Eigen::Matrix3d::Identity();  // K, symmetric
  Eigen::Matrix3d alignment = Eigen::Matrix3d::Identity();          // R, magnetometer to accel axes
  double alignment_angle_deg = 0;
  double field_ut = 0;
  NormSpread before, after;  // field norm over every sample used, raw / calibrated
  double dip_deg = 0;        // field below the horizontal, from the static poses
  double dip_std_before_deg = 0, dip_std_after_deg = 0;  // scatter over the poses
  double noise_ut = 0;  // per-axis noise seen within the static poses
  std::size_t samples = 0, poses = 0;
  int iterations = 0;
  std::vector<std::string> warnings;
};

/// Calibrates from a recording that turns the node through many orientations
/// with static poses (NaN magnetometer rows are skipped). acc_cal is the
/// accelerometer calibration the gravity directions come from (identity if
/// none is known: the alignment is then to the raw accelerometer axes).
/// Throws std::runtime_error for fewer than 50 magnetometer samples or 3
/// static poses.
MagCalResult calibrate_magnetometer(std::span<const Eigen::Vector3d> mag,
                                    std::span<const Eigen::Vector3d> acc,
                                    std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                    const sensor::AxisCalibration& acc_cal,
                                    const MagCalOptions& opt = {});

NormSpread norm_spread(const std::vector<Eigen::Vector3d>& v);

}  // namespace mimu::calib
