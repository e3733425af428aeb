// Sensor-to-segment calibration: where each segment's ISB frame sits in its
// node's sensor frame, and each segment's heading.
//
// Static (N-pose): while the subject stands still (checked: gyro RMS and the
// accelerometer's spread), gravity gives each segment's superior axis y in
// its node's frame. The anterior axis comes from the segment's own nominal
// strapping (node_axes, any rotation) made perpendicular to y, or, without
// one, from the functional calibration. Each segment's heading is its own:
// in the N-pose every segment faces the same way, so each gets a heading
// offset that turns its anterior axis onto the root segment's heading. In 6D
// every node's filter has its own heading, and that offset is what makes
// them agree; in 9D it removes the strapping's yaw error.
//
// Functional (Seel, Schauer, Raisch 2012, "Joint axis and position
// estimation from inertial measurement data by exploiting kinematic
// constraints", IEEE CCA, doi:10.1109/ICCA.2012.6402292): for a hinge joint
// the components of both segments' angular rates perpendicular to the joint
// axis have the same length, |g1 x j1| = |g2 x j2|, whatever the
// orientations; j1 and j2 (the axis in each sensor frame) are the
// least-squares solution (Gauss-Newton on two spherical angles each). This
// needs no heading, so it works in 6D. The rates are low-passed first (zero
// phase, CalibrationOptions::lowpass_hz): the straps and soft tissue vibrate
// about the segments' long axes at 8-20 Hz with several times the flexion
// rate, which would otherwise pull the axis onto the long axis. The knee's
// axis gives z of thigh and shank, the ankle's the foot's (with a shared
// heading the foot takes the shank's knee axis through the N-pose instead:
// the running foot's principal rate axis mixes in its inversion), the
// elbow's the upper arm's and forearm's. The two signs are made to agree by the axis'
// elevation above the horizontal, the same line seen from both segments;
// the absolute sign from node_axes, else from the joint flexing one way
// (mean flexion over the window positive). Checks: the axis at least
// min_axis_angle_deg from the segment's long axis, enough excitation, a fit
// residual small against the rate; failing ones refuse (BodyError naming the
// segment and the numbers) or, where node_axes can stand in, warn.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mimu/body/node_series.hpp"
#include "mimu/body/skeleton.hpp"

namespace mimu::body {

using Quatd = math::Quat<double>;

struct TimeWindow {
  double from_s = 0, to_s = 0;
};

struct SegmentCalibration {
  std::string segment, node;
  /// Segment frame in the sensor frame: q_segment = q_heading (x) q_sensor
  /// (x) q_segment_in_sensor (all to ENU).
  Quatd q_segment_in_sensor = Quatd(1, 0, 0, 0);
  /// Heading reset (reset.hpp): a rotation about the ENU vertical applied on
  /// the left of the segment's orientation, rad.
  double heading_offset_rad = 0;
  bool functional = false;         // z from the functional movements
  double functional_share = 0;     // 1 - (residual / rate)^2 of the hinge fit (1: a pure hinge)
  double functional_rate_dps = 0;  // RMS flexion rate (low-passed) over the window
  double axis_angle_deg = 0;       // between the functional axis and the static long axis
  std::string frame_source;        // "nominal", "functional (knee_r)", ...
};

struct BodyCalibration {
  std::string model;
  std::string method = "static";  // "static" or "static+functional"
  TimeWindow static_window;
  std::optional<TimeWindow> functional_window;
  std::vector<SegmentCalibration> segments;  // model order
  std::string fusion;                        // "6D" or "9D" (empty: not recorded)
  std::vector<std::string> warnings;         // checks that passed only just (not stored)

  /// Orientation of segment `i` from its node's orientation.
  Quatd segment_orientation(std::size_t i, const Quatd& q_sensor) const;
};

/// The nodes of the model's segments among `nodes`, in model order;
/// BodyError naming the missing node otherwise.
std::vector<const NodeSeries*> match_nodes(const BodyModel& model,
                                           const std::vector<NodeSeries>& nodes);

struct CalibrationOptions {
  /// Rest check of the static window: RMS gyro norm (deg/s) and RMS
  /// distance of the accelerometer from its mean (m/s^2). Quiet standing
  /// sways at 1-3 deg/s and 0.05 m/s^2; a sit-to-stand is 30+ deg/s.
  double max_rest_gyro_dps = 10.0;
  double max_rest_acc_spread = 0.5;
  /// Low-pass cut-off for the functional rates, Hz: gait's flexion rate sits
  /// below it, soft-tissue vibration (8-20 Hz) above.
  double lowpass_hz = 2.0;
  double min_excitation_dps = 20.0;   // RMS flexion rate the hinge fit needs
  double min_axis_angle_deg = 60.0;   // refuse an axis this close to the long axis
  double warn_axis_angle_deg = 75.0;  // warn below this
  double warn_residual_ratio = 0.6;   // warn when residual / rate exceeds it
  /// The nodes share one heading (9D, undisturbed): a segment without a
  /// hinge (pelvis, thorax) then takes z from its neighbours' functional
  /// axes through the N-pose, where all segment frames are parallel. In 6D
  /// the nodes' headings are unrelated and this is not possible.
  bool common_heading = false;
};

/// Static N-pose calibration over the window (seconds of each node's
/// time_s). `nodes` in model order (match_nodes). BodyError naming the node,
/// the segment and the measured motion when the window is not a rest, or a
/// segment without node_axes (then only calibrate_functional can finish it:
/// its frame is marked frame_source "gravity only").
BodyCalibration calibrate_static(const BodyModel& model,
                                 const std::vector<const NodeSeries*>& nodes, TimeWindow window,
                                 const CalibrationOptions& opt = {});

/// Refines `cal` with the functional movements in `window` (Seel et al.
/// 2012, above); the static window's mean gyro reading is taken as each
/// node's bias. Re-does the static heading offsets with the new frames.
void calibrate_functional(const BodyModel& model, const std::vector<const NodeSeries*>& nodes,
                          TimeWindow window, BodyCalibration& cal,
                          const CalibrationOptions& opt = {});

/// BodyError naming every segment whose anterior axis is still unknown (no
/// node_axes and no functional axis).
void require_complete(const BodyCalibration& cal);

/// Zero-phase low-pass (second-order Butterworth run forward and backward)
/// of a 3-axis series sampled at rate_hz.
std::vector<Eigen::Vector3d> lowpass_zero_phase(const std::vector<Eigen::Vector3d>& x,
                                                double rate_hz, double cutoff_hz);

struct HingeFit {
  Eigen::Vector3d j1, j2;   // unit axis in each sensor frame (signs not yet aligned)
  double residual_dps = 0;  // RMS of |g1 x j1| - |g2 x j2|
};
/// Seel et al. 2012 hinge-axis fit on two rate series (rad/s, same length),
/// Levenberg-Marquardt from the starting axes s1, s2 (the local minimum
/// nearest to them: the cost has several).
HingeFit fit_hinge_axis(const std::vector<Eigen::Vector3d>& g1,
                        const std::vector<Eigen::Vector3d>& g2, const Eigen::Vector3d& s1,
                        const Eigen::Vector3d& s2);

/// The same fit with each axis held perpendicular to its segment's long
/// axis (y1, y2: unit, in each sensor frame), as the ISB frames define the
/// flexion axis: one angle per axis about its long axis, searched over a
/// 3 deg grid of both (the cost's global minimum, not the nearest local one)
/// and refined. On real gait the free fit is ill-conditioned: it tilts the
/// axes towards the long axes to absorb the knee's axial rotation and the
/// soft tissue's slow turning about the long axis (on the qmt recording two
/// minima 14 deg apart within 0.5 % of residual); held perpendicular, the
/// minimum is single.
HingeFit fit_hinge_axis_perpendicular(const std::vector<Eigen::Vector3d>& g1,
                                      const std::vector<Eigen::Vector3d>& g2,
                                      const Eigen::Vector3d& y1, const Eigen::Vector3d& y2);

/// Principal axis of a rate series (largest eigenvector of sum g g^T) and its
/// eigenvalue share.
std::pair<Eigen::Vector3d, double> principal_axis(const std::vector<Eigen::Vector3d>& g);

nlohmann::json to_json(const BodyCalibration& cal);
/// Parses a calibration document; BodyError "<source>: field '<path>': ...".
/// With a model, checks that it is that model's calibration.
BodyCalibration calibration_from_json(const nlohmann::json& j, const std::string& source,
                                      const BodyModel* model = nullptr);
void write_body_calibration(const std::string& path, const BodyCalibration& cal);
BodyCalibration read_body_calibration(const std::string& path, const BodyModel* model = nullptr);

}  // namespace mimu::body
