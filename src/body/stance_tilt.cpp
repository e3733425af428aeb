#include "mimu/body/stance_tilt.hpp"
#include "mimu/math/units.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace mimu::body {
namespace {

using Vec3 = Eigen::Vector3d;

// Root of segment i's tree.
std::size_t root_of(const BodyModel& model, std::size_t i) {
  while (model.segments[i].parent >= 0) i = static_cast<std::size_t>(model.segments[i].parent);
  return i;
}

// Heading of a segment, rad: its anterior axis (ISB x) in the horizontal
// plane; the previous value while x is too close to the vertical to tell.
double heading_or(const Quatd& q, double previous) {
  const Vec3 x = math::rotate<double>(q, Vec3::UnitX());
  return std::hypot(x.x(), x.y()) > 0.2 ? std::atan2(x.y(), x.x()) : previous;
}

// Rotation vector (horizontal) of the shortest rotation taking v onto up.
Vec3 tilt_to_vertical(const Vec3& v) {
  const Vec3 axis = v.cross(Vec3::UnitZ());
  const double s = axis.norm();
  if (!(s > 1e-12)) return Vec3::Zero();
  return axis * (std::atan2(s, v.z()) / s);
}

// The foot's reading of gravity: its mean |a| over the static window.
double still_reading(const NodeSeries& n, const TimeWindow& w) {
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t k = sample_at(n, w.from_s); k < n.acc.size() && n.time_s[k] < w.to_s; ++k) {
    sum += n.acc[k].norm();
    ++count;
  }
  return count > 0 ? sum / static_cast<double>(count) : math::kStandardGravity;
}

}  // namespace

bool stance_tilt_applies(StanceTiltMode mode, const std::string& filter) {
  return mode == StanceTiltMode::kOn || (mode == StanceTiltMode::kAuto && filter == "robust");
}

StanceTiltMode parse_stance_tilt_mode(const std::string& s) {
  if (s == "auto") return StanceTiltMode::kAuto;
  if (s == "on") return StanceTiltMode::kOn;
  if (s == "off") return StanceTiltMode::kOff;
  throw BodyError(fmt::format("stance tilt '{}': expected auto, on or off", s));
}

StanceTiltReport correct_stance_tilt(const BodyModel& model, const BodyCalibration& cal,
                                     const std::vector<const NodeSeries*>& nodes,
                                     SegmentOrientationTable& seg, const StanceTiltOptions& opt) {
  StanceTiltReport rep;
  const std::size_t ns = model.segments.size();
  if (seg.size() < 2 || !(opt.time_constant_s > 0)) return rep;
  if (nodes.size() != ns || cal.segments.size() != ns || seg.quats.size() != ns)
    throw BodyError(fmt::format(
        "correct_stance_tilt: {} nodes, {} calibrated segments, {} table segments, {} model "
        "segments",
        nodes.size(), cal.segments.size(), seg.quats.size(), ns));
  const double gyr_max = opt.gyr_threshold_dps / math::kDegPerRad;
  double sum_sq = 0;
  std::size_t applied = 0;
  // One correction per tree of the model that holds a foot.
  for (std::size_t root = 0; root < ns; ++root) {
    if (model.segments[root].parent >= 0) continue;
    std::vector<std::size_t> chain, feet;
    for (std::size_t i = 0; i < ns; ++i) {
      if (root_of(model, i) != root) continue;
      chain.push_back(i);
      if (model.segments[i].parent >= 0 && model.segments[i].joint_type == JointType::kAnkle)
        feet.push_back(i);
    }
    if (feet.empty()) continue;
    std::vector<double> still_s(feet.size(), 0.0), g(feet.size());
    for (std::size_t j = 0; j < feet.size(); ++j)
      g[j] = still_reading(*nodes[feet[j]], cal.static_window);
    std::vector<std::size_t> stance_count(feet.size(), 0);
    Eigen::Vector2d held = Eigen::Vector2d::Zero();  // error in the root's heading frame
    double psi = 0;
    const std::size_t n = std::min(seg.size(), seg.quats[root].size());
    for (std::size_t k = 0; k < n; ++k) {
      const double dt = k == 0 ? 0.0 : seg.time_s[k] - seg.time_s[k - 1];
      psi = heading_or(seg.quats[root][k], psi);
      const double c = std::cos(psi), s = std::sin(psi);
      Eigen::Vector2d measured = Eigen::Vector2d::Zero();
      int standing = 0;
      for (std::size_t j = 0; j < feet.size(); ++j) {
        const std::size_t f = feet[j];
        const NodeSeries& node = *nodes[f];
        if (k >= node.size() || k >= node.acc.size() || k >= node.gyr.size()) continue;
        const Vec3& a = node.acc[k];
        const double an = a.norm();
        const bool still = node.gyr[k].norm() < gyr_max && std::abs(an - g[j]) < opt.acc_threshold;
        still_s[j] = still ? still_s[j] + dt : 0.0;
        if (!still || still_s[j] < opt.min_duration_s) continue;
        ++stance_count[j];
        // The sensor's specific force in the table's earth frame: q_segment
        // = q_heading (x) q_sensor (x) q_segment_in_sensor, so the sensor's
        // frame is the segment's turned back by q_segment_in_sensor.
        const Vec3 v = math::rotate<double>(
            seg.quats[f][k],
            math::rotate_inverse<double>(cal.segments[f].q_segment_in_sensor, a / an));
        const Vec3 r = tilt_to_vertical(v);
        measured += Eigen::Vector2d(c * r.x() + s * r.y(), -s * r.x() + c * r.y());
        ++standing;
      }
      if (standing > 0) {
        // dt of stance time per standing sample (both feet: their mean).
        const double w = std::min(1.0, dt / opt.time_constant_s);
        held += w * (measured / standing - held);
      }
      const Vec3 r(c * held.x() - s * held.y(), s * held.x() + c * held.y(), 0.0);
      const double angle = r.norm();
      if (angle > 0) {
        const Quatd q = math::quat_from_rotation_vector<double>(r);
        for (std::size_t i : chain)
          if (k < seg.quats[i].size())
            seg.quats[i][k] = math::quat_multiply<double>(q, seg.quats[i][k]);
      }
      sum_sq += angle * angle;
      ++applied;
      rep.max_deg = std::max(rep.max_deg, angle * math::kDegPerRad);
    }
    for (std::size_t j = 0; j < feet.size(); ++j) {
      rep.feet.push_back(model.segments[feet[j]].name);
      rep.stance_share.push_back(
          n > 0 ? static_cast<double>(stance_count[j]) / static_cast<double>(n) : 0.0);
    }
    rep.segments += chain.size();
  }
  rep.rms_deg =
      applied > 0 ? std::sqrt(sum_sq / static_cast<double>(applied)) * math::kDegPerRad : 0.0;
  return rep;
}

}  // namespace mimu::body
