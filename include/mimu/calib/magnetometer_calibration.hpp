// In-field magnetometer calibration (paper section 4.2, its [9]) from any
// recording that turns the node through many orientations: a hand-held sweep
// with no still pose at all, or a multi-pose session.
//
// 1. Soft iron K and hard iron b: the algebraic ellipsoid fit, then the
//    geometric (maximum-likelihood under isotropic noise) refinement of
//    |K (m - b)| = F, as Vasconcelos, Elkaim, Silvestre, Oliveira and Cardeira,
//    "Geometric approach to strapdown magnetometer calibration in sensor
//    frame", IEEE Trans. Instrum. Meas. 60(4), 2011, doi:10.1109/TIM.2010.2085390.
// 2. Coverage: the share of equal-area cells of the sphere the calibrated
//    field direction visits; an ellipsoid seen over a small cap is not
//    determined (the fit's K and b trade off), so a sweep below
//    MagCalOptions::min_coverage is refused.
// 3. Alignment R of the magnetometer axes to the accelerometer's (and the dip
//    d), from the constancy of the angle between gravity and the field
//    (u . R f = -sin d, the inertial-sensor constraint of Kok and Schon,
//    "Magnetometer calibration using inertial sensors", IEEE Sensors J.
//    16(14), 2016, doi:10.1109/JSEN.2016.2569160). Gravity u comes from the
//    static poses when at least 5 are found, otherwise from the whole sweep:
//    accelerometer and field are both carried by the gyro into one frame and
//    averaged over a 2 s window (gravity is constant in the earth frame,
//    the hand's acceleration averages to its velocity change over the window,
//    and a gyro bias cancels to first order in a centred window); windows
//    whose mean specific force is not g (fast motion) are dropped.
//    A second estimate uses the gyro alone: the field, rotated by the
//    integrated rate over 0.5 s, must match the next reading
//    (R f_j = dR^T R f_i); it also gives the gyro bias the windows use and
//    is reported as the cross-check of the two sensors.
// 4. Checks: the norm of the calibrated field on held-out parts of the
//    recording (fitted on alternate 5 s blocks, evaluated on the others), the
//    sensor noise (second differences), and the field's norm and dip over
//    time, split into segments where they change (a recording spliced from
//    different surroundings).
#pragma once

#include <Eigen/Core>
#include <optional>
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
  /// Refused below this share of the sphere's 200 equal-area cells visited
  /// by the field direction (a full hand-held sweep reaches 0.9, a 20-pose
  /// session with its gestures 0.4, turning about one axis only ~0.1).
  double min_coverage = 0.3;
  /// Gyroscope calibration for the sweep alignment (identity: raw rates).
  sensor::AxisCalibration gyr_cal;
  double window_s = 2.0;  // sweep alignment: averaging window
  /// Segments: a change of the field's norm by more than this share, or of
  /// its dip by more than split_dip_deg, lasting at least split_min_s.
  double split_norm = 0.02, split_dip_deg = 2.0, split_min_s = 2.0;
};

struct NormSpread {
  double mean = 0, std = 0, min = 0, max = 0;  // of |m|, uT
};

/// A stretch of the recording with one field (norm and dip).
struct FieldSegment {
  double t_start_s = 0, t_end_s = 0;
  double norm_ut = 0, dip_deg = 0;
};

struct MagCalResult {
  sensor::AxisCalibration calibration;                              // S^m = (R K)^-1, b_m
  Eigen::Matrix3d soft_iron_inverse = Eigen::Matrix3d::Identity();  // K, symmetric
  Eigen::Matrix3d alignment = Eigen::Matrix3d::Identity();          // R, magnetometer to accel axes
  double alignment_angle_deg = 0;
  std::string alignment_method;  // "static poses" or "sweep"
  double field_ut = 0;
  NormSpread before, after;  // field norm over every sample used, raw / calibrated
  double dip_deg = 0;        // field below the horizontal
  double dip_std_before_deg = 0, dip_std_after_deg = 0;  // scatter over poses or windows
  double noise_ut = 0;                                   // per-axis noise of one calibrated reading
  double coverage = 0;                                   // share of the sphere visited, 0..1
  /// Held out: std of the calibrated norm (uT) on the blocks the fit did not see.
  double heldout_norm_std_ut = 0;
  /// The gyro cross-check: the rotation magnetometer -> gyro axes from the
  /// rates, its angle from the accelerometer alignment, the residual (deg).
  double gyro_alignment_angle_deg = 0, gyro_vs_accel_deg = 0, gyro_residual_deg = 0;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();  // rad/s, left after gyr_cal
  std::size_t samples = 0, poses = 0, windows = 0;
  std::vector<FieldSegment> segments;  // more than one: the field changed
  int iterations = 0;
  std::vector<std::string> warnings;
};

/// Calibrates from a recording that turns the node through many orientations
/// (NaN magnetometer rows are skipped); static poses are used when there are
/// at least 5, otherwise the sweep. acc_cal is the accelerometer calibration
/// the gravity directions come from (identity if none is known: the
/// alignment is then to the raw accelerometer axes). Throws
/// std::runtime_error for fewer than 50 magnetometer samples, readings not on
/// an ellipsoid, coverage below min_coverage, or no gravity reference.
MagCalResult calibrate_magnetometer(std::span<const Eigen::Vector3d> mag,
                                    std::span<const Eigen::Vector3d> acc,
                                    std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                    const sensor::AxisCalibration& acc_cal,
                                    const MagCalOptions& opt = {});

/// K (symmetric) and b with |K (m - b)| = field (<= 0: the ellipsoid's
/// volume radius, returned in field); throws std::runtime_error when the
/// points do not lie on an ellipsoid.
void fit_ellipsoid(const std::vector<Eigen::Vector3d>& pts, double& field, Eigen::Matrix3d& k,
                   Eigen::Vector3d& b, const LmOptions& lm = {}, int* iterations = nullptr);

/// Share (0..1) of 200 equal-area cells of the unit sphere (10 bands of equal
/// height in z, 20 sectors each) that at least one direction falls in.
double sphere_coverage(std::span<const Eigen::Vector3d> directions);

/// Splits a time series of field probes (norm, dip) into segments where the
/// field stays the same (see MagCalOptions::split_*); the first segment
/// starts at 0 and the last ends at duration_s.
std::vector<FieldSegment> field_segments(const std::vector<double>& t,
                                         const std::vector<double>& norm,
                                         const std::vector<double>& dip_deg, double duration_s,
                                         const MagCalOptions& opt);

NormSpread norm_spread(const std::vector<Eigen::Vector3d>& v);

}  // namespace mimu::calib
