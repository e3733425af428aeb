#include "mimu/body/skeleton.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

namespace mimu::body {
namespace {

using nlohmann::json;

class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw BodyError(fmt::format("{}: field '{}': {}", source_, where, what));
  }

  void keys(const json& j, const std::string& where, const std::set<std::string>& known) const {
    if (!j.is_object()) fail(where, fmt::format("expected an object, found {}", j.type_name()));
    for (const auto& [k, v] : j.items())
      if (known.count(k) == 0)
        fail(where + "." + k, fmt::format("unknown field (known: {})", fmt::join(known, ", ")));
  }

  std::string string(const json& obj, const std::string& where, const char* key) const {
    if (!obj.contains(key)) fail(where + "." + key, "missing (it is required)");
    const json& v = obj.at(key);
    if (!v.is_string() || v.get<std::string>().empty())
      fail(where + "." + key, "expected a non-empty string");
    return v.get<std::string>();
  }

  Eigen::Vector3d vec3(const json& j, const std::string& where) const {
    if (!j.is_array() || j.size() != 3) fail(where, "expected an array of 3 numbers");
    Eigen::Vector3d v;
    for (std::size_t i = 0; i < 3; ++i) {
      if (!j[i].is_number() || !std::isfinite(j[i].get<double>()))
        fail(fmt::format("{}[{}]", where, i), "expected a finite number");
      v[static_cast<Eigen::Index>(i)] = j[i].get<double>();
    }
    return v;
  }

  // A sensor axis "+x".."-z" or any vector [x, y, z] (normalised).
  Eigen::Vector3d direction(const json& obj, const std::string& where, const char* key) const {
    if (!obj.contains(key)) fail(where + "." + key, "missing (it is required)");
    if (obj.at(key).is_string()) return axis(obj, where, key);
    const Eigen::Vector3d v = vec3(obj.at(key), where + "." + key);
    if (v.norm() < 1e-6) fail(where + "." + key, "a zero vector has no direction");
    return v.normalized();
  }

  // "+x", "-y", ... -> the unit vector along that sensor axis.
  Eigen::Vector3d axis(const json& obj, const std::string& where, const char* key) const {
    const std::string s = string(obj, where, key);
    const std::string w = where + "." + key;
    if (s.size() != 2 || (s[0] != '+' && s[0] != '-') || s[1] < 'x' || s[1] > 'z')
      fail(w, fmt::format("'{}' is not a sensor axis (+x, -x, +y, -y, +z, -z)", s));
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    v[s[1] - 'x'] = s[0] == '+' ? 1.0 : -1.0;
    return v;
  }

 private:
  std::string source_;
};

JointType joint_type(const Reader& r, const std::string& where, const std::string& s) {
  static const std::pair<const char*, JointType> kTypes[] = {
      {"hip", JointType::kHip},     {"knee", JointType::kKnee},
      {"ankle", JointType::kAnkle}, {"shoulder", JointType::kShoulder},
      {"elbow", JointType::kElbow}, {"wrist", JointType::kWrist},
      {"neck", JointType::kNeck}};
  for (const auto& [n, t] : kTypes)
    if (s == n) return t;
  r.fail(where, fmt::format("unknown joint type '{}' (hip, knee, ankle, shoulder, elbow, wrist, "
                            "neck)",
                            s));
}

}  // namespace

const char* joint_type_name(JointType t) {
  switch (t) {
    case JointType::kHip:
      return "hip";
    case JointType::kKnee:
      return "knee";
    case JointType::kAnkle:
      return "ankle";
    case JointType::kShoulder:
      return "shoulder";
    case JointType::kElbow:
      return "elbow";
    case JointType::kWrist:
      return "wrist";
    case JointType::kNeck:
      return "neck";
  }
  return "?";
}

const char* side_name(Side s) {
  return s == Side::kRight ? "right" : s == Side::kLeft ? "left" : "centre";
}

int BodyModel::find(const std::string& segment) const {
  for (std::size_t i = 0; i < segments.size(); ++i)
    if (segments[i].name == segment) return static_cast<int>(i);
  return -1;
}

std::vector<int> BodyModel::joints() const {
  std::vector<int> out;
  for (std::size_t i = 0; i < segments.size(); ++i)
    if (segments[i].parent >= 0) out.push_back(static_cast<int>(i));
  return out;
}

BodyModel parse_body_model(const json& j, const std::string& source) {
  const Reader r(source);
  if (!j.is_object()) throw BodyError(fmt::format("{}: expected a JSON object", source));
  r.keys(j, "model", {"name", "description", "segments"});
  BodyModel m;
  m.source = source;
  m.name = r.string(j, "model", "name");
  if (!j.contains("segments") || !j.at("segments").is_array() || j.at("segments").empty())
    r.fail("model.segments", "expected a non-empty array of segments");
  std::set<std::string> nodes, joints;
  for (std::size_t i = 0; i < j.at("segments").size(); ++i) {
    const json& s = j.at("segments")[i];
    const std::string w = fmt::format("segments[{}]", i);
    r.keys(s, w,
           {"name", "parent", "joint", "joint_type", "side", "offset_m", "end_m", "node",
            "node_axes"});
    Segment seg;
    seg.name = r.string(s, w, "name");
    if (m.find(seg.name) >= 0) r.fail(w + ".name", fmt::format("'{}' appears twice", seg.name));
    seg.node = r.string(s, w, "node");
    if (!nodes.insert(seg.node).second)
      r.fail(w + ".node", fmt::format("node '{}' sits on two segments", seg.node));
    if (s.contains("parent")) {
      const std::string p = r.string(s, w, "parent");
      seg.parent = m.find(p);
      if (seg.parent < 0)
        r.fail(w + ".parent", fmt::format("'{}' is not a segment listed before '{}'", p, seg.name));
      seg.joint = r.string(s, w, "joint");
      if (!joints.insert(seg.joint).second)
        r.fail(w + ".joint", fmt::format("joint '{}' appears twice", seg.joint));
      seg.joint_type = joint_type(r, w + ".joint_type", r.string(s, w, "joint_type"));
    } else if (i != 0) {
      r.fail(w + ".parent", "missing (only the first segment, the root, has no parent)");
    } else {
      for (const char* k : {"joint", "joint_type"})
        if (s.contains(k)) r.fail(w + "." + k, "the root segment has no joint");
    }
    if (s.contains("side")) {
      const std::string side = r.string(s, w, "side");
      if (side == "right") {
        seg.side = Side::kRight;
      } else if (side == "left") {
        seg.side = Side::kLeft;
      } else if (side == "centre" || side == "center") {
        seg.side = Side::kCentre;
      } else {
        r.fail(w + ".side", fmt::format("'{}' is not right, left or centre", side));
      }
    }
    if (!s.contains("offset_m")) r.fail(w + ".offset_m", "missing (it is required)");
    seg.offset_m = r.vec3(s.at("offset_m"), w + ".offset_m");
    if (s.contains("end_m")) seg.end_m = r.vec3(s.at("end_m"), w + ".end_m");
    if (s.contains("node_axes")) {
      const json& ax = s.at("node_axes");
      const std::string wa = w + ".node_axes";
      if (ax.is_object() && ax.contains("q_segment_in_sensor")) {
        r.keys(ax, wa, {"q_segment_in_sensor"});
        const json& q = ax.at("q_segment_in_sensor");
        if (!q.is_array() || q.size() != 4)
          r.fail(wa + ".q_segment_in_sensor", "expected [w, x, y, z]");
        Eigen::Vector4d v;
        for (std::size_t c = 0; c < 4; ++c) {
          if (!q[c].is_number() || !std::isfinite(q[c].get<double>()))
            r.fail(fmt::format("{}.q_segment_in_sensor[{}]", wa, c), "expected a finite number");
          v[static_cast<Eigen::Index>(c)] = q[c].get<double>();
        }
        if (std::abs(v.norm() - 1.0) > 1e-3)
          r.fail(wa + ".q_segment_in_sensor",
                 fmt::format("not a unit quaternion (norm {:.6f})", v.norm()));
        v.normalize();
        const Eigen::Quaterniond eq(v[0], v[1], v[2], v[3]);
        const Eigen::Matrix3d rm = eq.toRotationMatrix();
        seg.node_anterior = rm.col(0);
        seg.node_superior = rm.col(1);
      } else {
        r.keys(ax, wa, {"anterior", "superior"});
        seg.node_anterior = r.direction(ax, wa, "anterior");
        seg.node_superior = r.direction(ax, wa, "superior");
        const double c = seg.node_anterior.dot(seg.node_superior);
        if (std::abs(c) > 0.5)
          r.fail(wa, fmt::format("anterior and superior are {:.0f} deg apart; they must be "
                                 "roughly perpendicular (the superior one is made exactly so)",
                                 std::acos(std::clamp(c, -1.0, 1.0)) * 180 / 3.14159265358979));
        seg.node_anterior =
            (seg.node_anterior - seg.node_anterior.dot(seg.node_superior) * seg.node_superior)
                .normalized();
      }
      seg.has_node_axes = true;
    }
    m.segments.push_back(std::move(seg));
  }
  return m;
}

BodyModel read_body_model(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BodyError(fmt::format("{}: cannot open the body model", path));
  json j;
  try {
    j = json::parse(in);
  } catch (const json::parse_error& e) {
    throw BodyError(fmt::format("{}: not valid JSON ({})", path, e.what()));
  }
  return parse_body_model(j, path);
}

}  // namespace mimu::body
