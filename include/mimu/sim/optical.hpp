// What an optical motion-capture system (the paper's OptiTrack, experiment 2,
// Figure 7) records of a marker body fixed on a simulated node: the marker
// body's orientation in the system's own world frame, at its own rate and on
// its own clock, with marker noise and occlusions.
//
// Frames (all quaternions rotate the second-named frame's vectors into the
// first's, the project's convention):
//   q_OM(tau) = q_OE (x) q_ES(t) (x) q_SM,   tau = t + clock_offset_s,
// q_ES the true sensor orientation (sensor to ENU), q_SM the constant
// marker-body-to-sensor rotation (how the marker tree sits on the node),
// q_OE the constant ENU-to-optical-world rotation (e.g. a y-up world whose
// axes point anywhere in the room). Recovering q_SM and q_OE is the hand-eye
// calibration of the paper's [12]; recovering the clock offset is what the
// paper's "first set of sudden movements" is for.
#pragma once

#include <cstdint>
#include <vector>

#include "mimu/sim/handheld.hpp"
#include "mimu/sim/motion.hpp"

namespace mimu::sim {

struct OpticalParams {
  double rate_hz = 120.0;  // OptiTrack systems run at 100-240 Hz
  /// ENU -> optical world. Default: a y-up world (x east, y up, z south)
  /// turned 30 deg about its vertical y: q_y(30 deg) (x) q_x(-90 deg).
  Quat world_from_enu = Quat(0.6830127, -0.6830127, 0.1830127, 0.1830127);
  /// Marker body -> sensor frame (the rigid body's axes as the user defined
  /// them in the motion-capture software).
  Quat sensor_from_marker = Quat(0.9238795, 0.0, 0.3826834, 0.0);
  /// Optical timestamp minus IMU time of the same instant (s).
  double clock_offset_s = 0.0;
  /// Orientation noise of the marker fit, rms per axis (rad).
  double noise_rad = 0.0005;
  /// Occlusions: episodes per second of recording, each lasting a random
  /// time in occlusion_s; occluded rows are NaN (as OptiTrack exports them).
  double occlusions_per_s = 0.03;
  Range occlusion_s{0.05, 0.6};
};

/// An optical recording: time_ns on the optical clock, quat = q_OM [w, x, y,
/// z], NaN rows where the marker body was not seen.
struct OpticalTrack {
  double rate_hz = 0.0;
  std::vector<std::int64_t> time_ns;
  std::vector<Eigen::Vector4d> quat;
  std::size_t size() const { return time_ns.size(); }
};

/// Samples the marker body on `node` over the IMU time span [0, duration_s]:
/// every optical frame whose instant t = tau - clock_offset_s falls in it.
/// Deterministic in (node motion, params, seed).
OpticalTrack simulate_optical(const NodeMount& node, double duration_s, const OpticalParams& p,
                              std::uint64_t seed);

}  // namespace mimu::sim
