// The body model: segments, the joints between them and the node strapped to
// each (docs/body.md has the JSON schema).
//
// Segment frames follow the ISB recommendations (Wu et al. 2002, 2005): x
// anterior, y superior (along the long axis, towards the proximal joint), z to
// the right, for every segment on both sides. In the reference pose (N-pose:
// standing upright, arms by the sides, palms facing the thighs) every segment
// frame is parallel to the same body frame, which is also the BVH rest pose.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mimu::body {

/// A bad model or calibration file; what() names the file and the field.
class BodyError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The joint between a segment and its parent, which fixes the angle
/// decomposition and its signs (joint_angles.hpp).
enum class JointType { kHip, kKnee, kAnkle, kShoulder, kElbow, kWrist, kNeck };
enum class Side { kRight, kLeft, kCentre };

struct Segment {
  std::string name;
  int parent = -1;                         // index into BodyModel::segments; -1: the root
  std::string joint;                       // e.g. "knee_r" (empty for the root)
  JointType joint_type = JointType::kHip;  // meaningful when parent >= 0
  Side side = Side::kCentre;
  /// Root: its position in the rest pose (m, body frame, y up); others: the
  /// joint's position in the parent's frame (m).
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
  std::optional<Eigen::Vector3d> end_m;  // end of a leaf segment, in its own frame
  std::string node;                      // name of the node strapped to it
  /// Nominal strapping, optional (`node_axes`): the segment's anterior and
  /// superior directions in the node's sensor frame, from sensor axes
  /// ("+x".."-z"), any two vectors, or a quaternion q_segment_in_sensor. The
  /// calibration takes from it only what gravity and the functional axes
  /// leave open: the anterior direction of a segment without a hinge, and
  /// the sign of a functional axis.
  bool has_node_axes = false;
  Eigen::Vector3d node_anterior = Eigen::Vector3d::UnitX();  // unit, perpendicular to superior
  Eigen::Vector3d node_superior = Eigen::Vector3d::UnitY();

  /// A foot: the segment below an ankle joint.
  bool is_foot() const { return parent >= 0 && joint_type == JointType::kAnkle; }
};

struct BodyModel {
  std::string name;
  std::string source;             // file it was read from
  std::vector<Segment> segments;  // parents before children

  /// Index of a segment by name, or -1.
  int find(const std::string& segment) const;
  /// Segments that have a parent (one joint each), in model order.
  std::vector<int> joints() const;
};

/// Reads a model JSON file; BodyError "<file>: field '<path>': <what>".
BodyModel read_body_model(const std::string& path);
/// The same from a parsed document (`source` names it in errors).
BodyModel parse_body_model(const nlohmann::json& j, const std::string& source);

const char* joint_type_name(JointType t);
const char* side_name(Side s);

}  // namespace mimu::body
