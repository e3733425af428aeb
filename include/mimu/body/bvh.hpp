// BVH export (Biovision hierarchy, as Blender's importer reads it) and a small
// parser for checking files.
//
// Hierarchy: one joint per model segment, named after the segment, in model
// order; OFFSETs from the model (metres). The ROOT has 6 channels
// (Xposition Yposition Zposition Zrotation Xrotation Yrotation), every other
// joint 3 (Zrotation Xrotation Yrotation): the rotation is Rz Rx Ry in that
// order, the ISB joint sequence of joint_angles.hpp. Leaf segments with an
// end_m get an End Site.
//
// Frames: BVH is Y-up. The rest pose (all channels 0) is the N-pose with the
// subject facing +X, Y up, Z to the subject's right: the ISB segment frames.
// World axes: X = East, Y = Up, Z = South (right-handed), so a subject facing
// East has zero root rotation. The root rotation is the root segment's
// orientation in that world; a joint's is its segment relative to its parent
// segment. The root position stays at the model's rest position (the suit
// measures no translation). Frame Time = 1 / rate.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"

namespace mimu::body {

/// ENU -> BVH world rotation (X = East, Y = Up, Z = South).
Quatd bvh_world_from_enu();

/// Writes the model's hierarchy and one frame per sample of `seg`, every
/// `decimate`-th sample (Frame Time grows accordingly).
void write_bvh(const std::string& path, const BodyModel& model, const SegmentOrientationTable& seg,
               int decimate = 1);

struct BvhJoint {
  std::string name;
  int parent = -1;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  std::vector<std::string> channels;
  bool has_end_site = false;
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();
};

struct BvhFile {
  std::vector<BvhJoint> joints;  // file order
  std::size_t frame_count = 0;
  double frame_time_s = 0;
  std::vector<std::vector<double>> frames;  // one row of channel values per frame
  std::size_t channel_count() const;
  /// World rotation (joint to BVH world) of every joint in frame f, from the
  /// rotation channels in their listed order.
  std::vector<Quatd> world_rotations(std::size_t f) const;
};

/// Parses a BVH file; BodyError "<file>:<line>: <what>" on anything it does
/// not expect (a frame with the wrong number of values, a missing brace...).
BvhFile read_bvh(const std::string& path);

}  // namespace mimu::body
