// One node's fused orientation beside its calibrated readings: what the body
// layer works from, offline (fuse_node) or live (the joint-angle plugin gets
// the hub's orientations).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mimu/body/skeleton.hpp"
#include "mimu/eval/offline.hpp"
#include "mimu/io/recording.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::body {

struct NodeSeries {
  std::string name;
  double rate_hz = 0;
  std::vector<double> time_s;
  std::vector<math::Quat<double>> quat;   // fused, sensor to ENU
  std::vector<Eigen::Vector3d> gyr, acc;  // calibrated (Eq. 4-6), rad/s, m/s^2
  std::size_t size() const { return quat.size(); }
};

/// Runs the filter of `opt` over a recording and keeps the calibrated
/// readings (opt.calibration applied, when set) beside its orientations.
NodeSeries fuse_node(const io::Recording& rec, const std::string& name,
                     const eval::RunOptions& opt);

/// The filter options for the node of model segment i: opt, with the robust
/// filter's stance-phase gravity update (fusion::RobustParams::stance_update)
/// switched on for a foot, a segment below an ankle joint, unless opt's
/// params set it. A foot stands still on the ground in every stance, the one
/// segment whose sensor then measures gravity alone; elsewhere (and for the
/// other filters) opt is returned as it is.
eval::RunOptions segment_run_options(const BodyModel& model, std::size_t i, eval::RunOptions opt);

/// Index of the first sample at or after t (size() when none).
std::size_t sample_at(const NodeSeries& n, double t_s);

}  // namespace mimu::body
