// Relative-heading correction between adjacent segments from the joints'
// kinematic constraints, for 6D tracking (no magnetometer) and magnetically
// disturbed 9D: each node's filter keeps its own heading, which drifts with
// the gyro bias about the vertical, so the static calibration's heading
// offsets age. A hinge-like joint (knee, ankle; the elbow in its 2-DoF form
// below) ties the heading of the distal segment to the proximal one: its
// flexion axis is one line, z of both segment frames, so its direction in
// the horizontal plane must be the same seen from either segment. The
// heading difference of the two axis projections, weighted by how
// horizontal both are (the constraint says nothing when the axis is
// vertical), drives a first-order filter on the distal segment's heading
// (time constant tau): slow enough that the joint's own ab/adduction and
// axial rotation (a few degrees, back and forth within a stride) average
// out, fast enough for gyro heading drift.
//
// After Laidig, Müller, Seel 2017, "Automatic anatomical calibration for
// IMU-based elbow angle measurement in disturbed magnetic fields", Current
// Directions in Biomedical Engineering 3(2), doi:10.1515/cdbme-2017-0035, and
// Laidig, Lehmann, Bégin, Seel 2019, "Magnetometer-free realtime inertial
// motion tracking by exploitation of kinematic constraints in 2-DoF joints",
// IEEE EMBC, doi:10.1109/EMBC.2019.8857535, which estimate the heading offset
// from the joint constraint; here in the simpler hinge-axis form, causal
// (the same per sample live and offline).
//
// The hips (3 DoF) give no such constraint at any instant, but
// in gait and in quiet standing their axial rotation and ab/adduction swing
// about a neutral value within each stride: averaged over many strides the
// flexion axes of pelvis and thigh still point the
// same way. The same filter with a time constant of many strides
// (free_joint_time_constant_s) keeps the joint's mean heading difference at
// its static value, which removes the 6D drift between the segments while
// leaving each stride's rotation. It cannot tell a rotation held for longer
// than that time constant (standing with the toes turned out) from drift.
//
// The elbow is a 2-DoF joint (Laidig et al. 2017, 2019 above): flexion
// about an axis fixed in the upper arm, pronation about the forearm's long
// axis. The forearm's own z turns with pronation, so the elbow's constraint
// is that the upper arm's z stays perpendicular to the forearm's long axis
// y: one equation in the forearm's heading, informative only as far as the
// forearm leaves the vertical (hanging, its heading is its pronation, free).
//
// The shoulders: in 6D each upper arm's heading comes from the N-pose with
// its frame about the long axis from the elbow's functional axis; an error
// of that frame by an angle about the long axis turns the arm's heading by
// the same angle, and the arm then swings across the thorax's sagittal
// plane (on the qmt recording: 55-75 deg off, both arms). In gait the arms
// swing in the sagittal plane of the trunk, mostly passively as pendulums
// from the shoulders (Meyns, Bruijn, Duysens 2013, "The how and why of arm
// swing during human walking", Gait & Posture 38(4):555-562). While an arm swings clearly (the
// humerus within 45 deg of the thorax's long axis, a swing of at least 3 deg
// RMS four times longer than wide over about 3 s), the principal direction
// of its swing in the thorax's horizontal plane drives the upper arm's turn
// about the vertical, with time constant arm_swing_time_constant_s, and the
// same turn back about its own long axis: the long axis (and with it
// flexion and abduction) is corrected, its internal rotation stays what the
// static pose gave. The forearm and hand turn with the upper arm as one
// rigid body, so the elbow's angles stay those of its two sensors (the
// elbow's constraint, applied after, corrects their relative heading). Any
// clear swing of the hanging arm feeds it, not only gait's (a reach or lift
// beyond 45 deg does not; still arms give no swing); between swings the
// turn found is kept. The neck is left alone: the head turns on its own for long spells.
#pragma once

#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"

namespace mimu::body {

struct JointHeadingOptions {
  /// Hinge-like joints (knee, ankle, elbow): the flexion axis is one line.
  double time_constant_s = 4.0;
  /// The hips (3 DoF):
  /// no instantaneous constraint, but the joint's axial rotation swings about
  /// its neutral value within every stride (a few degrees, about 1 s), so
  /// over many strides the flexion axes of the two segments still point the
  /// same way on average. Much longer than a stride, much shorter than the
  /// minutes over which 6D headings drift apart. 0: not corrected.
  double free_joint_time_constant_s = 10.0;
  /// The shoulders: the time constant over which the arm's swing is turned
  /// into the thorax's sagittal plane (see above); 0: not corrected.
  double arm_swing_time_constant_s = 10.0;
};

struct JointHeadingReport {
  std::vector<std::string> joints;             // the corrected joints
  std::vector<double> final_deg, max_abs_deg;  // the distal segment's correction
};

/// Corrects the table in place (distal segments turned about the vertical;
/// the upper arms as described above),
/// joints in model order so that each distal segment follows its already
/// corrected parent.
JointHeadingReport correct_joint_headings(const BodyModel& model, SegmentOrientationTable& seg,
                                          const JointHeadingOptions& opt = {});

/// Whole-body heading reset at a time window: every segment is turned about
/// the vertical to the root segment's heading, averaged over the window
/// (body::reset_body_heading on the table). BodyError when the window holds
/// no samples.
void reset_headings_at(SegmentOrientationTable& seg, double from_s, double to_s);

}  // namespace mimu::body
