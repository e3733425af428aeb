#include "mimu/body/calibration.hpp"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <fstream>
#include <numbers>

namespace mimu::body {
namespace {

using nlohmann::json;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

struct Span {
  std::size_t begin = 0, end = 0;
};

Span window_span(const NodeSeries& n, TimeWindow w, const char* what) {
  const Span s{sample_at(n, w.from_s), sample_at(n, w.to_s)};
  if (s.end <= s.begin)
    throw BodyError(fmt::format("node '{}': no samples in the {} window [{:g}, {:g}] s", n.name,
                                what, w.from_s, w.to_s));
  return s;
}

// Sign-aligned mean of unit quaternions: fine for the small spread of a rest.
Quatd mean_quat(const NodeSeries& n, Span s) {
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  for (std::size_t k = s.begin; k < s.end; ++k)
    sum += n.quat[k].dot(n.quat[s.begin]) < 0 ? Eigen::Vector4d(-n.quat[k]) : n.quat[k];
  return math::quat_normalized<double>(sum);
}

Vec3 mean_of(const std::vector<Vec3>& v, Span s) {
  Vec3 sum = Vec3::Zero();
  for (std::size_t k = s.begin; k < s.end; ++k) sum += v[k];
  return sum / static_cast<double>(s.end - s.begin);
}

Quatd frame_quat(const Vec3& x, const Vec3& y, const Vec3& z) {
  Mat3 r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return math::quat_from_rotation_matrix<double>(r);
}

bool is_hinge(JointType t) {
  return t == JointType::kHip || t == JointType::kKnee || t == JointType::kAnkle ||
         t == JointType::kElbow;
}

}  // namespace

Quatd BodyCalibration::segment_orientation(std::size_t i, const Quatd& q_sensor) const {
  const SegmentCalibration& s = segments[i];
  Quatd q = math::quat_multiply<double>(q_sensor, s.q_segment_in_sensor);
  if (s.heading_offset_rad != 0) {
    const Quatd h(std::cos(0.5 * s.heading_offset_rad), 0, 0, std::sin(0.5 * s.heading_offset_rad));
    q = math::quat_multiply<double>(h, q);
  }
  return q;
}

std::vector<const NodeSeries*> match_nodes(const BodyModel& model,
                                           const std::vector<NodeSeries>& nodes) {
  std::vector<const NodeSeries*> out;
  for (const Segment& s : model.segments) {
    const NodeSeries* found = nullptr;
    for (const NodeSeries& n : nodes)
      if (n.name == s.node) found = &n;
    if (found == nullptr)
      throw BodyError(fmt::format("{}: segment '{}' needs node '{}', which the recording lacks",
                                  model.source, s.name, s.node));
    out.push_back(found);
  }
  return out;
}

BodyCalibration calibrate_static(const BodyModel& model,
                                 const std::vector<const NodeSeries*>& nodes, TimeWindow window) {
  if (nodes.size() != model.segments.size())
    throw BodyError(fmt::format("calibrate_static: {} nodes for the {} segments of '{}'",
                                nodes.size(), model.segments.size(), model.name));
  const std::size_t n = nodes.size();
  std::vector<Vec3> up(n);
  std::vector<Quatd> q(n);
  Vec3 forward = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Span s = window_span(*nodes[i], window, "static");
    const Vec3 f = mean_of(nodes[i]->acc, s);
    if (f.norm() < 1.0)
      throw BodyError(
          fmt::format("node '{}': mean specific force {:.3f} m/s^2 in the static "
                      "window: not a rest",
                      nodes[i]->name, f.norm()));
    up[i] = f.normalized();
    q[i] = mean_quat(*nodes[i], s);
    // The nominal anterior axis, made horizontal in ENU.
    const Segment& seg = model.segments[i];
    Vec3 a = math::rotate<double>(q[i], seg.node_anterior);
    a.z() = 0;
    if (a.norm() > 1e-3) forward += a.normalized();
  }
  if (forward.norm() < 1e-3)
    throw BodyError(
        "calibrate_static: the nodes' nominal anterior axes cancel out; check "
        "node_axes in the model");
  forward.normalize();
  BodyCalibration cal;
  cal.model = model.name;
  cal.method = "static";
  cal.static_window = window;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 y = up[i];
    Vec3 x = math::rotate_inverse<double>(q[i], forward);
    x -= x.dot(y) * y;
    if (x.norm() < 1e-3)
      throw BodyError(
          fmt::format("node '{}': the forward direction is vertical in its frame", nodes[i]->name));
    x.normalize();
    SegmentCalibration sc;
    sc.segment = model.segments[i].name;
    sc.node = model.segments[i].node;
    sc.q_segment_in_sensor = frame_quat(x, y, x.cross(y));
    cal.segments.push_back(sc);
  }
  return cal;
}

void calibrate_functional(const BodyModel& model, const std::vector<const NodeSeries*>& nodes,
                          TimeWindow window, BodyCalibration& cal) {
  const std::size_t n = nodes.size();
  if (n != model.segments.size() || cal.segments.size() != n)
    throw BodyError("calibrate_functional: nodes, model and calibration do not match");
  std::vector<Vec3> bias(n);
  for (std::size_t i = 0; i < n; ++i)
    bias[i] = mean_of(nodes[i]->gyr, window_span(*nodes[i], cal.static_window, "static"));
  // Per segment: sum of w_rel w_rel^T and the sample count.
  struct Scatter {
    Mat3 sum = Mat3::Zero();
    double count = 0;
  };
  std::vector<Scatter> scatter(n);
  for (int c : model.joints()) {
    const Segment& seg = model.segments[static_cast<std::size_t>(c)];
    if (!is_hinge(seg.joint_type)) continue;
    const std::size_t ci = static_cast<std::size_t>(c), pi = static_cast<std::size_t>(seg.parent);
    const NodeSeries& child = *nodes[ci];
    const NodeSeries& parent = *nodes[pi];
    const Span s = window_span(child, window, "functional");
    for (std::size_t k = s.begin; k < s.end && k < parent.size(); ++k) {
      // Parent rate seen from the child's sensor frame.
      const Quatd q_pc =
          math::quat_multiply<double>(math::quat_conjugate<double>(child.quat[k]), parent.quat[k]);
      const Vec3 w_child =
          (child.gyr[k] - bias[ci]) - math::rotate<double>(q_pc, Vec3(parent.gyr[k] - bias[pi]));
      const Vec3 w_parent = math::rotate_inverse<double>(q_pc, w_child);
      scatter[ci].sum += w_child * w_child.transpose();
      scatter[pi].sum += w_parent * w_parent.transpose();
      scatter[ci].count += 1;
      scatter[pi].count += 1;
    }
  }
  constexpr double kMinRateDps = 5.0;  // below this, a hinge axis is mostly noise
  for (std::size_t i = 0; i < n; ++i) {
    SegmentCalibration& sc = cal.segments[i];
    if (scatter[i].count == 0) continue;
    const Mat3 m = scatter[i].sum / scatter[i].count;
    sc.functional_rate_dps = std::sqrt(m.trace()) * kRadToDeg;
    if (sc.functional_rate_dps < kMinRateDps) continue;
    const Eigen::SelfAdjointEigenSolver<Mat3> eig(m);
    Vec3 z = eig.eigenvectors().col(2).normalized();
    sc.functional_share = eig.eigenvalues()[2] / eig.eigenvalues().sum();
    const Mat3 r = math::rotation_matrix<double>(sc.q_segment_in_sensor);
    if (z.dot(r.col(2)) < 0) z = -z;
    Vec3 y = r.col(1) - r.col(1).dot(z) * z;
    if (y.norm() < 1e-3) continue;  // the hinge axis is vertical: keep the static frame
    y.normalize();
    sc.q_segment_in_sensor = frame_quat(y.cross(z), y, z);
    sc.functional = true;
  }
  cal.method = "static+functional";
  cal.functional_window = window;
}

json to_json(const BodyCalibration& cal) {
  json j;
  j["model"] = cal.model;
  j["method"] = cal.method;
  j["static_window_s"] = {cal.static_window.from_s, cal.static_window.to_s};
  if (cal.functional_window)
    j["functional_window_s"] = {cal.functional_window->from_s, cal.functional_window->to_s};
  j["segments"] = json::array();
  for (const SegmentCalibration& s : cal.segments) {
    json e;
    e["segment"] = s.segment;
    e["node"] = s.node;
    const Quatd& q = s.q_segment_in_sensor;
    e["q_segment_in_sensor"] = {q[0], q[1], q[2], q[3]};
    e["heading_offset_deg"] = s.heading_offset_rad * kRadToDeg;
    e["functional"] = s.functional;
    if (s.functional_rate_dps > 0) {
      e["functional_share"] = s.functional_share;
      e["functional_rate_dps"] = s.functional_rate_dps;
    }
    j["segments"].push_back(e);
  }
  return j;
}

BodyCalibration calibration_from_json(const json& j, const std::string& source,
                                      const BodyModel* model) {
  auto fail = [&](const std::string& where, const std::string& what) {
    throw BodyError(fmt::format("{}: field '{}': {}", source, where, what));
  };
  auto number = [&](const json& v, const std::string& where) {
    if (!v.is_number() || !std::isfinite(v.get<double>())) fail(where, "expected a finite number");
    return v.get<double>();
  };
  auto string = [&](const json& o, const std::string& where, const char* key) {
    if (!o.contains(key) || !o.at(key).is_string()) fail(where + key, "missing or not a string");
    return o.at(key).get<std::string>();
  };
  auto window = [&](const json& v, const std::string& where) {
    if (!v.is_array() || v.size() != 2) fail(where, "expected [from_s, to_s]");
    const TimeWindow w{number(v[0], where + "[0]"), number(v[1], where + "[1]")};
    if (w.to_s <= w.from_s) fail(where, "to_s must be after from_s");
    return w;
  };
  if (!j.is_object()) throw BodyError(fmt::format("{}: expected a JSON object", source));
  BodyCalibration cal;
  cal.model = string(j, "", "model");
  cal.method = string(j, "", "method");
  if (cal.method != "static" && cal.method != "static+functional")
    fail("method", fmt::format("'{}' is not static or static+functional", cal.method));
  if (!j.contains("static_window_s")) fail("static_window_s", "missing (it is required)");
  cal.static_window = window(j.at("static_window_s"), "static_window_s");
  if (j.contains("functional_window_s"))
    cal.functional_window = window(j.at("functional_window_s"), "functional_window_s");
  if (!j.contains("segments") || !j.at("segments").is_array())
    fail("segments", "missing or not an array");
  for (std::size_t i = 0; i < j.at("segments").size(); ++i) {
    const json& e = j.at("segments")[i];
    const std::string w = fmt::format("segments[{}].", i);
    if (!e.is_object()) fail(w, "expected an object");
    SegmentCalibration s;
    s.segment = string(e, w, "segment");
    s.node = string(e, w, "node");
    if (!e.contains("q_segment_in_sensor") || !e.at("q_segment_in_sensor").is_array() ||
        e.at("q_segment_in_sensor").size() != 4)
      fail(w + "q_segment_in_sensor", "expected [w, x, y, z]");
    for (std::size_t c = 0; c < 4; ++c)
      s.q_segment_in_sensor[static_cast<Eigen::Index>(c)] =
          number(e.at("q_segment_in_sensor")[c], fmt::format("{}q_segment_in_sensor[{}]", w, c));
    const double norm = s.q_segment_in_sensor.norm();
    if (std::abs(norm - 1.0) > 1e-3)
      fail(w + "q_segment_in_sensor", fmt::format("not a unit quaternion (norm {:.6f})", norm));
    s.q_segment_in_sensor /= norm;
    if (e.contains("heading_offset_deg"))
      s.heading_offset_rad =
          number(e.at("heading_offset_deg"), w + "heading_offset_deg") / kRadToDeg;
    if (e.contains("functional")) {
      if (!e.at("functional").is_boolean()) fail(w + "functional", "expected true or false");
      s.functional = e.at("functional").get<bool>();
    }
    if (e.contains("functional_share"))
      s.functional_share = number(e.at("functional_share"), w + "functional_share");
    if (e.contains("functional_rate_dps"))
      s.functional_rate_dps = number(e.at("functional_rate_dps"), w + "functional_rate_dps");
    cal.segments.push_back(s);
  }
  if (model != nullptr) {
    if (cal.model != model->name)
      fail("model", fmt::format("calibration of '{}', not of the model '{}' ({})", cal.model,
                                model->name, model->source));
    if (cal.segments.size() != model->segments.size())
      fail("segments", fmt::format("{} segments; the model '{}' has {}", cal.segments.size(),
                                   model->name, model->segments.size()));
    for (std::size_t i = 0; i < cal.segments.size(); ++i)
      if (cal.segments[i].segment != model->segments[i].name ||
          cal.segments[i].node != model->segments[i].node)
        fail(fmt::format("segments[{}]", i),
             fmt::format("'{}' on node '{}'; the model has '{}' on '{}' here",
                         cal.segments[i].segment, cal.segments[i].node, model->segments[i].name,
                         model->segments[i].node));
  }
  return cal;
}

void write_body_calibration(const std::string& path, const BodyCalibration& cal) {
  std::ofstream out(path, std::ios::binary);
  out << to_json(cal).dump(2) << "\n";
  if (!out) throw BodyError(fmt::format("{}: cannot write the calibration", path));
}

BodyCalibration read_body_calibration(const std::string& path, const BodyModel* model) {
  std::ifstream in(path);
  if (!in) throw BodyError(fmt::format("{}: cannot open the body calibration", path));
  json j;
  try {
    j = json::parse(in);
  } catch (const json::parse_error& e) {
    throw BodyError(fmt::format("{}: not valid JSON ({})", path, e.what()));
  }
  return calibration_from_json(j, path, model);
}

}  // namespace mimu::body
