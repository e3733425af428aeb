// Accelerometer and gyroscope calibration (paper section 4.2): finds the S
// and b of Eq. 1-2 so that Eq. 4-5 give calibrated readings.
//
// Frames. Gravity's norm fixes S^a only up to a rotation (S^a and S^a R fit
// equally well), so S^a is taken lower triangular: the calibrated x axis is
// the accelerometer's x sensitive axis and y lies in the plane of its x and y
// axes (Tedaldi et al., ICRA 2014). The gyroscope and magnetometer are then
// calibrated into that frame, so all three sensors of a node share it.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "mimu/calib/least_squares.hpp"
#include "mimu/calib/static_detector.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::calib {

struct AccelCalOptions {
  double gravity = 9.81;  // local gravity norm, m/s^2
  StaticOptions detection;
  int min_poses = 9;  // 9 unknowns: 3 scales, 3 misalignments, 3 biases
  LmOptions lm;
};

struct AccelCalResult {
  sensor::AxisCalibration calibration;      // S^a lower triangular, b_a
  std::vector<Interval> poses;              // static intervals used (first: initial rest)
  std::vector<Eigen::Vector3d> pose_means;  // raw mean per pose, m/s^2
  /// |a_cal| - g per pose, m/s^2, with S = I, b = 0 and after the fit.
  std::vector<double> residual_before, residual_after;
  double rms_before = 0, rms_after = 0;
  /// Leave-one-out: |a_cal| - g of each pose from a fit without it (empty
  /// with fewer than 10 poses), and its RMS; the expected RMS from the
  /// sensor noise alone (per-sample noise over the initial rest / sqrt of
  /// the pose length; 0 when unknown).
  std::vector<double> residual_heldout;
  double rms_heldout = 0, noise_floor = 0;
  /// One-sigma uncertainty of b_a (m/s^2) and of the diagonal of S^a
  /// (relative), from the fit's covariance.
  Eigen::Vector3d bias_sigma = Eigen::Vector3d::Zero();
  Eigen::Vector3d scale_sigma = Eigen::Vector3d::Zero();
  double rcond = 0;
  int iterations = 0;
  std::vector<std::string> warnings;  // e.g. poses that do not excite an axis
};

/// Multi-position calibration (the paper's [8]): detects the static poses
/// and fits K = S^-1 (lower triangular) and b so that |K (a_raw - b)| = g for
/// every pose mean (nonlinear least squares on the gravity norm). Throws
/// std::runtime_error when fewer than min_poses poses are found.
AccelCalResult calibrate_accelerometer(std::span<const Eigen::Vector3d> acc,
                                       std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                       const AccelCalOptions& opt = {});

/// Same fit from given pose means (for callers with their own detection).
AccelCalResult fit_accelerometer(const std::vector<Eigen::Vector3d>& pose_means,
                                 const AccelCalOptions& opt = {});

/// Sensor noise of one reading (rad/s or m/s^2, the RMS over the axes of
/// their standard deviations) over an interval.
double interval_noise(std::span<const Eigen::Vector3d> v, const Interval& iv);

struct GyroCalResult {
  sensor::AxisCalibration calibration;
  Eigen::Vector3d bias_sigma = Eigen::Vector3d::Zero();  // rad/s, 1 sigma
  /// Per motion (pose-to-pose) or per turn-table step: the error before (S =
  /// I, with the bias removed) and after the fit; degrees for motions
  /// (angle between predicted and measured gravity), deg/s for steps.
  std::vector<double> residual_before, residual_after;
  double rms_before = 0, rms_after = 0;
  /// Held out (poses: fitted on every other motion, evaluated on the rest,
  /// both ways; turn-table: leave one step out), same unit; the residual the
  /// sensor noise alone explains (0: unknown).
  double rms_heldout = 0, noise_floor = 0;
  bool bias_only = false;  // only b was estimated (no residuals)
  double rcond = 0;
  int iterations = 0;
  std::vector<std::string> warnings;
};

/// The in-field quick calibration: the mean rate over a rest, its sigma from
/// the scatter (white noise only).
Eigen::Vector3d static_gyro_bias(std::span<const Eigen::Vector3d> gyr, const Interval& rest,
                                 Eigen::Vector3d* sigma = nullptr);

/// Without a turn-table (Tedaldi et al. 2014): b_g from the first static
/// interval (the initial rest), then S^g so that the gyro, integrated over
/// each motion between consecutive static poses, rotates the gravity
/// direction of one pose (calibrated accelerometer) into that of the next.
/// Needs the static intervals of the same recording (detect_static).
GyroCalResult calibrate_gyroscope_poses(std::span<const Eigen::Vector3d> gyr,
                                        std::span<const Eigen::Vector3d> acc, double rate_hz,
                                        const sensor::AxisCalibration& acc_cal,
                                        const std::vector<Interval>& statics,
                                        const LmOptions& lm = {});

/// One turn-table plateau: the table turns at a known constant rate (rad/s,
/// in the frame the node is mounted in) during [t_start_s, t_end_s].
struct TurntableStep {
  double t_start_s = 0, t_end_s = 0;
  Eigen::Vector3d rate = Eigen::Vector3d::Zero();
};

/// Turn-table calibration: mean raw rate on each plateau = S^g w + b_g, linear
/// least squares for all 12 unknowns. Needs rates spanning three axes (at
/// least 4 steps); throws std::runtime_error otherwise or for a step outside
/// the recording.
GyroCalResult calibrate_gyroscope_turntable(std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                            const std::vector<TurntableStep>& steps);

/// Turn-table steps from JSON: {"steps": [{"t_start_s", "t_end_s",
/// "rate_dps": [x, y, z]}]}; errors name the file and field.
std::vector<TurntableStep> read_turntable_json(const std::string& path);

/// The rotation from body frame at sample a to sample b, integrating the
/// calibrated rate K (w - b) (trapezoid with the coning term); as [w,x,y,z].
Eigen::Vector4d integrate_rotation(std::span<const Eigen::Vector3d> gyr, std::size_t a,
                                   std::size_t b, double dt, const Eigen::Matrix3d& k,
                                   const Eigen::Vector3d& bias);

/// The lower-triangular S with S Q = s for some rotation Q (positive diagonal):
/// what a gravity-norm calibration can recover of a true S (for tests and
/// reports), and Q, the rotation from the true frame to the calibrated one.
void lower_triangular_factor(const Eigen::Matrix3d& s, Eigen::Matrix3d& l, Eigen::Matrix3d& q);

}  // namespace mimu::calib
