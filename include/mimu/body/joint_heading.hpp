// Relative-heading correction between adjacent segments from the joints'
// kinematic constraints, for 6D tracking (no magnetometer) and magnetically
// disturbed 9D: each node's filter keeps its own heading, which drifts with
// the gyro bias about the vertical, so the static calibration's heading
// offsets age. A hinge-like joint (knee, ankle, elbow) ties the heading of
// the distal segment to the proximal one: its flexion axis is one line,
// z of both segment frames, so its direction in the horizontal plane must be
// the same seen from either segment. The heading difference of the two axis
// projections, weighted by how horizontal both are (the constraint says
// nothing when the axis is vertical), drives a first-order filter on the
// distal segment's heading (time constant tau): slow enough that the
// joint's own ab/adduction and axial rotation (a few degrees, back and forth
// within a stride) average out, fast enough for gyro heading drift.
//
// After Laidig, Müller, Seel 2017, "Automatic anatomical calibration for
// IMU-based elbow angle measurement in disturbed magnetic fields", Current
// Directions in Biomedical Engineering 3(2), doi:10.1515/cdbme-2017-0035, and
// Laidig, Lehmann, Bégin, Seel 2019, "Magnetometer-free realtime inertial
// motion tracking by exploitation of kinematic constraints in 2-DoF joints",
// IEEE EMBC, doi:10.1109/EMBC.2019.8857535, which estimate the heading offset
// from the joint constraint; here in the simpler hinge-axis form, causal
// (the same per sample live and offline). The hips and the neck (3 DoF)
// constrain nothing: their heading rests on the static calibration and the
// filters' drift.
#pragma once

#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"

namespace mimu::body {

struct JointHeadingOptions {
  double time_constant_s = 4.0;
};

struct JointHeadingReport {
  std::vector<std::string> joints;             // the corrected joints
  std::vector<double> final_deg, max_abs_deg;  // the distal segment's correction
};

/// Corrects the table in place (distal segments turned about the vertical),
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
