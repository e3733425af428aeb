// Body tracking against the simulator's truth: simulate a gait session with
// realistic mounting rotations (and, optionally, the functional-calibration
// phase), fuse every node, calibrate sensor to segment, compute the joint
// angles and compare them with the angles of the true segment rotations.
// `mimu body eval` reports it; body_eval_test checks it.
#pragma once

#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"
#include "mimu/body/stance_tilt.hpp"
#include "mimu/sim/gait.hpp"

namespace mimu::body {

struct SimSessionOptions {
  std::string scenario = "walking";  // walking or running
  std::uint64_t seed = 1;
  double rate_hz = 1000.0;
  double internal_rate_hz = 10000.0;
  double walk_s = 20.0;  // seconds of gait after the ramp
  double mount_offset_deg = 20.0;
  /// Radius of the walkway, m; 0 keeps the scenario's (an 8 m circle).
  double path_radius_m = 0.0;
  /// Every node at a uniformly random orientation on its segment (the
  /// simulator's gait.mount_random), not near its nominal axes.
  bool mount_random = false;
  /// Soft-tissue wobble about each segment's long axis (sim/soft_tissue.hpp):
  /// 1 = the RMS rates of the real qmt recording, 0 = rigid mounts.
  double soft_tissue_scale = 0.0;
  bool functional_phase = true;
  std::string filter = "robust";
  bool use_magnetometer = true;
  /// The feet fused with the robust filter's stance-phase gravity update
  /// (segment_run_options). Off by default: it levels the feet, but not the
  /// shanks, whose lean the feet then no longer share, so the ankle angles
  /// come out worse (docs/body.md); evaluate_session's stance tilt
  /// correction levels the whole chain instead.
  bool foot_stance_update = false;
};

struct SimSession {
  BodyModel model;
  sim::GaitParams gait;
  double gait_start_s = 0, full_gait_s = 0, duration_s = 0;
  TimeWindow static_window, functional_window;
  std::vector<NodeSeries> nodes;          // fused, model order
  bool magnetometer = true;               // fused in 9D
  std::string filter;                     // the filter the nodes were fused with
  std::vector<io::Recording> recordings;  // raw readings, model order
  std::vector<sensor::NodeCalibration> sensor_calibrations;
  /// True segment orientations (ISB frames): the bones', without the
  /// soft-tissue wobble of the sensors on them.
  SegmentOrientationTable truth;
  std::vector<Quatd> truth_segment_in_sensor;  // per segment
  std::vector<sim::LegAngles> analytic_right;  // the gait model's own angles per sample
};

/// The sim's segment frame (x forward, y left, z up) -> ISB (x anterior, y
/// superior, z right): q_isb = q_sim (x) sim_to_isb().
Quatd sim_to_isb();

/// Simulates and fuses the session; the model must name the simulator's
/// segments as nodes (config/body/lower_body.json).
SimSession simulate_session(const BodyModel& model, const SimSessionOptions& opt);

/// Fuses the session's recordings again with another filter (the feet with
/// the stance-phase gravity update if foot_stance_update).
void refuse_session(SimSession& s, const std::string& filter, bool use_magnetometer = true,
                    bool foot_stance_update = false);

struct ChannelError {
  std::string channel;
  double rmse_deg = 0, max_abs_deg = 0;
};

struct SessionEvaluation {
  BodyCalibration calibration;
  JointAngleTable estimate, truth;
  std::vector<ChannelError> errors;     // every channel, over the full gait
  std::vector<double> mount_error_deg;  // estimated vs true sensor-to-segment, per segment
  /// RMS angle between estimated and true segment orientation over the
  /// scored gait, per segment: the filter's error plus the calibration's.
  std::vector<double> segment_error_deg;
  const ChannelError* find(const std::string& channel) const;
};

/// Calibrates (static; with `functional` also the functional movements) and
/// scores the joint angles over the gait after its ramp. In 6D (the session
/// fused without magnetometer) the segments' headings are corrected from the
/// knee and ankle axes as `mimu body angles` does (joint_heading.hpp). The
/// estimated segments' axial rotations are low-passed at axial_lowpass_hz
/// (lowpass_axial_segments; 0: not) before scoring, as the offline commands
/// do by default. The whole chain's tilt is corrected from the feet's
/// stances (stance_tilt.hpp) after the heading correction, as the offline
/// commands do: by default (kAuto) when the session was fused with the
/// robust filter.
SessionEvaluation evaluate_session(const SimSession& s, bool functional,
                                   double axial_lowpass_hz = kDefaultAxialLowpassHz,
                                   StanceTiltMode stance_tilt = StanceTiltMode::kAuto,
                                   const StanceTiltOptions& stance_tilt_options = {});

}  // namespace mimu::body
