// Temporal and spatial alignment of an optical reference to an IMU recording
// (the paper's experiment 2: "first set of sudden movements for computing
// temporal alignment", hand-eye calibration after [12]).
//
// With q_OM the optical marker orientation in the optical world, q_ES the
// sensor orientation in ENU, X = q_SM (marker -> sensor) and Y = q_OE (ENU ->
// optical world), q_OM(t + offset) = Y (x) q_ES(t) (x) X. We find
//  1. the clock offset by cross-correlating the angular-rate norms of both
//     systems (the gyro's, and the optical one from differentiated
//     quaternions; a norm does not depend on the frame it is expressed in);
//  2. X from the rates too: the body rates obey w_S = R(X) w_M, a Wahba
//     problem solved in closed form by SVD (Kabsch);
//  3. Y from the two directions that define ENU: "up" is the accelerometer's
//     specific force at rest and "north" the horizontal part of the
//     magnetometer's field during the initial rest (where the filters take
//     their heading from), both carried into the optical world by q_OM X*.
// The reference is then slerped onto the IMU's time base and re-expressed as
// q_ES = Y* (x) q_OM (x) X*, the recording's opt_quat.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mimu/io/recording.hpp"
#include "mimu/sensor/calibration.hpp"
#include "mimu/sim/optical.hpp"

namespace mimu::exp {

/// Reads an optical track: CSV with the header `time_ns,qw,qx,qy,qz` (NaN
/// rows: occluded). Throws io::IoError naming the file, line and column.
sim::OpticalTrack read_optical_csv(const std::string& path);
/// Writes the same layout (NaN written as "nan").
void write_optical_csv(const std::string& path, const sim::OpticalTrack& track);

struct AlignOptions {
  double max_offset_s = 2.0;  // the clock offset is searched in +-this
  /// Applied to the IMU's raw gyro, accelerometer and magnetometer first.
  std::optional<sensor::NodeCalibration> calibration;
  double rest_rate_dps = 4.0;   // |w| below this (and |f| near g) is rest
  double min_rate_dps = 30.0;   // samples used for X: |w| above this
  double max_gap_factor = 2.5;  // optical frames further apart than this many periods: a gap
  /// Robust fitting: drop glitch frames (marker swaps, flips) before the
  /// fit, a frame that leaves both the slerp of its neighbours and of the
  /// frames three away by more than glitch_deg, then trim the rate pairs
  /// whose residual exceeds trim_factor x the median residual plus
  /// trim_floor_dps and fit X again (three rounds).
  bool robust = false;
  double glitch_deg = 10.0, trim_factor = 3.0, trim_floor_dps = 10.0;
  /// The fit-quality thresholds alignment_quality_failures applies (see
  /// docs/experiments.md): the rate-norm correlation at the offset, and the
  /// rate residual relative to the rms rate of the samples used.
  double min_correlation = 0.9, max_relative_residual = 0.2;
  /// Robust fitting that has to trim more than this share of the rate pairs
  /// is not dropping glitches but fitting garbage: refused too.
  double max_trimmed_share = 0.3;
};

struct AlignResult {
  double time_offset_s = 0;  // optical time minus IMU time of the same instant
  double correlation = 0;    // peak normalised correlation of the rate norms
  Eigen::Vector4d sensor_from_marker = Eigen::Vector4d(1, 0, 0, 0);  // X = q_SM
  Eigen::Vector4d world_from_enu = Eigen::Vector4d(1, 0, 0, 0);      // Y = q_OE
  double rate_residual_dps = 0;  // rms |w_S - R(X) w_M| over the samples used for X
  double relative_residual = 0;  // the same over the rms |w_S| of those samples
  std::size_t rate_samples = 0, rest_samples = 0, heading_samples = 0;
  /// Robust fitting: optical frames dropped as glitches, rate pairs trimmed.
  std::size_t glitch_frames = 0, trimmed_pairs = 0;
  /// The optical frames the fit used (glitch frames NaN): what
  /// resample_reference should be given after a robust fit.
  sim::OpticalTrack cleaned;
  /// The correlation curve of the coarse search, for the report's figure.
  std::vector<double> lag_s, lag_correlation;
};

/// Estimates offset, X and Y. Throws std::invalid_argument (naming what is
/// missing) when the recordings do not overlap, have no motion or no rest.
AlignResult estimate_alignment(const io::Recording& imu, const sim::OpticalTrack& optical,
                               const AlignOptions& opt = {});

/// Frames of the track that jump away from their neighbours (see
/// AlignOptions::glitch_deg) set to NaN; count returned in `dropped`.
sim::OpticalTrack drop_glitch_frames(const sim::OpticalTrack& track, double glitch_deg,
                                     double max_gap_factor, std::size_t* dropped = nullptr);

/// Which documented thresholds the fit misses (empty: it is good enough):
/// correlation below min_correlation, relative residual above
/// max_relative_residual, more than max_trimmed_share of the pairs trimmed.
std::vector<std::string> alignment_quality_failures(const AlignResult& r,
                                                    const AlignOptions& opt = {});

/// The optical reference as sensor-to-ENU orientations at the IMU's sample
/// times (NaN where occluded or outside the optical recording).
std::vector<Eigen::Vector4d> resample_reference(const io::Recording& imu,
                                                const sim::OpticalTrack& optical,
                                                const AlignResult& a, double max_gap_factor = 2.5);

/// The IMU recording with ref_quat replaced by the aligned reference.
io::Recording aligned_recording(const io::Recording& imu, const sim::OpticalTrack& optical,
                                const AlignResult& a, double max_gap_factor = 2.5);

}  // namespace mimu::exp
