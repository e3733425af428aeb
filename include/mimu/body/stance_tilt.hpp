// Chain-wide tilt correction from the feet's stances.
//
// Every node's filter levels itself on its low-passed specific force (the
// robust filter's tau_acc low-pass in a near-inertial frame, VQF-style). On a
// curve that low-pass holds part of the centripetal acceleration v^2 / r,
// which turns with the heading slowly enough to pass: in running on an 8 m
// circle (3.2 m/s, 1.3 m/s^2) every segment's "vertical" leans the same way
// by about 6 deg. The joint angles hardly see it (both sides of a joint lean
// together), the segments' orientations do.
//
// A foot standing on the ground has no velocity and no acceleration: its
// accelerometer then measures gravity alone, the true vertical in its sensor
// frame. The stance detector is the zero-velocity detector of pedestrian
// dead reckoning, thresholds on the angular rate and on | |a| - g | held for
// a minimum time: E. Foxlin, "Pedestrian tracking with shoe-mounted inertial
// sensors", IEEE Computer Graphics and Applications 25(6) (2005) 38-46,
// doi:10.1109/MCG.2005.140; I. Skog, P. Handel, J.-O. Nilsson and J.
// Rantakokko, "Zero-velocity detection: an algorithm evaluation", IEEE
// Transactions on Biomedical Engineering 57(11) (2010) 2657-2666,
// doi:10.1109/TBME.2010.2060723. The thresholds are the robust filter's
// (fusion::RobustParams::stance_*), where they are argued.
//
// During a stance the rotation that takes the foot sensor's measured
// specific force, expressed in the earth frame through the foot's estimated
// orientation, onto the vertical is the tilt error of the foot: a small
// rotation about a horizontal axis. Because the lean comes from the motion
// of the whole body, not from one segment, it is the same for the segments
// above the foot, so the one correction is applied on the left (earth frame)
// of every segment of the foot's chain (the model tree holding the foot):
// the feet are levelled and, all segments turning together, the joint
// angles stay those of the sensors.
//
// The error is held between stances and low-passed over them, expressed in
// the root segment's heading frame (turned about the vertical with the
// pelvis): on a curve the centripetal lean points to the centre, fixed in
// the body's heading frame while it turns through the earth frame, so what
// is held stays right while the runner goes round (at 3.2 m/s on 8 m the
// heading turns 8 deg between two stances). Causal: the same per sample
// live and offline.
//
// Which filters: the correction assumes that the segments share the feet's
// lean. That is the robust filter's error: its inclination is the
// low-passed specific force in a near-inertial frame, whose residual is the
// body's sustained acceleration, the same for every segment. EKF#2 levels
// each sample on the accelerometer with a gate on |a|, so a running foot's
// error is its own (simulated, straight running: feet 11.9 / 11.6 deg, pelvis
// 1.7 deg), which the correction would carry into the whole chain; by default
// (kAuto) the correction runs for the robust filter only.
//
// The still foot's reading of gravity is taken from its own accelerometer
// over the static calibration window (the mean |a| there), not from the
// standard gravity: a real sensor's scale error alone can exceed the
// threshold (qmt's left foot reads 10.14 m/s^2 standing).
//
// In 6D each node's filter has its own heading frame; the body layer's
// table shares one frame through the static calibration's heading offsets
// and the joints' relative-heading correction (joint_heading.hpp), which
// must run first: the correction is measured and applied in that frame.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"

namespace mimu::body {

enum class StanceTiltMode { kAuto, kOn, kOff };

/// kOn, or kAuto with the robust filter ("robust").
bool stance_tilt_applies(StanceTiltMode mode, const std::string& filter);

/// "auto", "on" or "off"; BodyError otherwise.
StanceTiltMode parse_stance_tilt_mode(const std::string& s);

struct StanceTiltOptions {
  /// deg/s: |w| of the foot's calibrated gyro below this
  /// (fusion::RobustParams::stance_gyr_threshold_dps).
  double gyr_threshold_dps = 30.0;
  /// m/s^2: | |a| - g | below this (fusion::RobustParams::stance_acc_threshold),
  /// g the foot's mean |a| over the calibration's static window (the
  /// standard gravity when the window holds none of its samples).
  double acc_threshold = 0.2;
  /// s: both conditions this long before a sample counts
  /// (fusion::RobustParams::stance_min_duration_s).
  double min_duration_s = 0.02;
  /// s of stance: time constant of the held error's approach to the
  /// measured one, counted over stance samples only (held in between). A
  /// running foot's flat phase lasts about 0.07 s, so one stance takes out
  /// half of a change; the strides' own alternation of the lean
  /// (left and right foot, each stance at its own phase of the body's sway)
  /// averages over a few strides. 0: no correction.
  double time_constant_s = 0.1;
};

struct StanceTiltReport {
  std::vector<std::string> feet;     // the segments whose stances are used
  std::vector<double> stance_share;  // of each foot's samples in stance
  std::size_t segments = 0;          // segments corrected
  double rms_deg = 0, max_deg = 0;   // of the applied correction over the recording
};

/// The correction sample by sample (causal), for one model: what
/// correct_stance_tilt runs over a table, and what a live pipeline keeps per
/// chain (feed every frame to update(), in order).
class StanceTilt {
 public:
  /// still_gravity: per model segment, its sensor's |a| standing still, m/s^2
  /// (only the feet's are read; empty: the standard gravity).
  StanceTilt(const BodyModel& model, const BodyCalibration& cal,
             std::vector<double> still_gravity = {}, const StanceTiltOptions& opt = {});

  /// One sample dt s after the last (0 for the first): q holds every
  /// segment's orientation (model order, as segment_orientations gives
  /// them, after any heading correction), gyr and acc every segment's
  /// node's calibrated readings (rad/s, m/s^2; only the feet's are read).
  /// Corrects q in place and returns the angle of the correction applied, rad
  /// (the largest over the model's chains).
  double update(double dt, std::vector<Quatd>& q, const std::vector<Eigen::Vector3d>& gyr,
                const std::vector<Eigen::Vector3d>& acc);

  const std::vector<std::size_t>& feet() const { return feet_; }
  /// Samples each foot (feet() order) was in stance.
  const std::vector<std::size_t>& stance_samples() const { return stance_count_; }
  /// Segments in a chain with a foot.
  std::size_t corrected_segments() const;
  /// The earth-frame turn the last update() applied to a segment (on the
  /// left of its orientation; identity outside a foot's chain): what a live
  /// pipeline applies to the segments it serves between updates.
  Quatd turn(std::size_t segment) const;

 private:
  struct Chain {
    std::size_t root = 0;
    std::vector<std::size_t> segments, feet;         // feet: indices into feet_
    Eigen::Vector2d held = Eigen::Vector2d::Zero();  // in the root's heading frame, rad
    double psi = 0;                                  // root heading, rad
    Quatd turn = Quatd(1, 0, 0, 0);                  // applied by the last update
  };
  StanceTiltOptions opt_;
  std::vector<Quatd> segment_in_sensor_;
  std::vector<Chain> chains_;
  std::vector<int> chain_of_;  // per segment: index into chains_, -1: none
  std::vector<std::size_t> feet_, stance_count_;
  std::vector<double> gravity_, still_s_;
};

/// Per model segment, its sensor's |a| standing still as the correction
/// takes it (StanceTilt's still_gravity): a foot's mean |a| over
/// cal.static_window (the standard gravity when the window holds none of its
/// samples), the standard gravity for the other segments. nodes in model
/// order (match_nodes); BodyError when their count is not the model's.
std::vector<double> stance_still_gravity(const BodyModel& model, const BodyCalibration& cal,
                                         const std::vector<const NodeSeries*>& nodes);

/// Corrects the table in place: nodes in model order (match_nodes, the
/// nodes the table was made from), cal the calibration it was made with.
/// Run it on segment_orientations' table after any heading correction and
/// before lowpass_axial_segments. A model without a foot (a segment below
/// an ankle joint) is left as it is. The feet's still gravity is their mean
/// |a| over cal.static_window.
StanceTiltReport correct_stance_tilt(const BodyModel& model, const BodyCalibration& cal,
                                     const std::vector<const NodeSeries*>& nodes,
                                     SegmentOrientationTable& seg,
                                     const StanceTiltOptions& opt = {});

}  // namespace mimu::body
