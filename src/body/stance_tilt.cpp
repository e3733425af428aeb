#include "mimu/body/stance_tilt.hpp"
#include "mimu/math/units.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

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

StanceTilt::StanceTilt(const BodyModel& model, const BodyCalibration& cal,
                       std::vector<double> still_gravity, const StanceTiltOptions& opt)
    : opt_(opt), gravity_(std::move(still_gravity)) {
  const std::size_t ns = model.segments.size();
  if (cal.segments.size() != ns)
    throw BodyError(fmt::format("StanceTilt: {} calibrated segments, {} model segments",
                                cal.segments.size(), ns));
  if (!gravity_.empty() && gravity_.size() != ns)
    throw BodyError(
        fmt::format("StanceTilt: {} still gravities, {} model segments", gravity_.size(), ns));
  if (gravity_.empty()) gravity_.assign(ns, math::kStandardGravity);
  for (const auto& c : cal.segments) segment_in_sensor_.push_back(c.q_segment_in_sensor);
  // One correction per tree of the model that holds a foot.
  for (std::size_t root = 0; root < ns; ++root) {
    if (model.segments[root].parent >= 0) continue;
    Chain ch;
    ch.root = root;
    for (std::size_t i = 0; i < ns; ++i) {
      if (root_of(model, i) != root) continue;
      ch.segments.push_back(i);
      if (model.segments[i].is_foot()) {
        ch.feet.push_back(feet_.size());
        feet_.push_back(i);
      }
    }
    if (!ch.feet.empty()) chains_.push_back(std::move(ch));
  }
  chain_of_.assign(ns, -1);
  for (std::size_t c = 0; c < chains_.size(); ++c)
    for (std::size_t i : chains_[c].segments) chain_of_[i] = static_cast<int>(c);
  stance_count_.assign(feet_.size(), 0);
  still_s_.assign(feet_.size(), 0.0);
}

std::size_t StanceTilt::corrected_segments() const {
  std::size_t n = 0;
  for (const auto& ch : chains_) n += ch.segments.size();
  return n;
}

Quatd StanceTilt::turn(std::size_t segment) const {
  const int c = segment < chain_of_.size() ? chain_of_[segment] : -1;
  return c < 0 ? Quatd(1, 0, 0, 0) : chains_[static_cast<std::size_t>(c)].turn;
}

double StanceTilt::update(double dt, std::vector<Quatd>& q, const std::vector<Vec3>& gyr,
                          const std::vector<Vec3>& acc) {
  if (!(opt_.time_constant_s > 0)) return 0;
  const double gyr_max = opt_.gyr_threshold_dps / math::kDegPerRad;
  double largest = 0;
  for (Chain& ch : chains_) {
    ch.psi = heading_or(q[ch.root], ch.psi);
    const double c = std::cos(ch.psi), s = std::sin(ch.psi);
    Eigen::Vector2d measured = Eigen::Vector2d::Zero();
    int standing = 0;
    for (std::size_t j : ch.feet) {
      const std::size_t f = feet_[j];
      const Vec3& a = acc[f];
      const double an = a.norm();
      const bool still = gyr[f].norm() < gyr_max && std::abs(an - gravity_[f]) < opt_.acc_threshold;
      still_s_[j] = still ? still_s_[j] + dt : 0.0;
      if (!still || still_s_[j] < opt_.min_duration_s) continue;
      ++stance_count_[j];
      // The sensor's specific force in the earth frame: q_segment =
      // q_heading (x) q_sensor (x) q_segment_in_sensor, so the sensor's
      // frame is the segment's turned back by q_segment_in_sensor.
      const Vec3 v =
          math::rotate<double>(q[f], math::rotate_inverse<double>(segment_in_sensor_[f], a / an));
      const Vec3 r = tilt_to_vertical(v);
      measured += Eigen::Vector2d(c * r.x() + s * r.y(), -s * r.x() + c * r.y());
      ++standing;
    }
    // dt of stance time per sample with a foot standing (both: their mean).
    if (standing > 0)
      ch.held += std::min(1.0, dt / opt_.time_constant_s) * (measured / standing - ch.held);
    const Vec3 r(c * ch.held.x() - s * ch.held.y(), s * ch.held.x() + c * ch.held.y(), 0.0);
    const double angle = r.norm();
    ch.turn = angle > 0 ? math::quat_from_rotation_vector<double>(r) : Quatd(1, 0, 0, 0);
    if (angle > 0)
      for (std::size_t i : ch.segments) q[i] = math::quat_multiply<double>(ch.turn, q[i]);
    largest = std::max(largest, angle);
  }
  return largest;
}

std::vector<double> stance_still_gravity(const BodyModel& model, const BodyCalibration& cal,
                                         const std::vector<const NodeSeries*>& nodes) {
  const std::size_t ns = model.segments.size();
  if (nodes.size() != ns)
    throw BodyError(
        fmt::format("stance_still_gravity: {} nodes, {} model segments", nodes.size(), ns));
  std::vector<double> gravity(ns, math::kStandardGravity);
  for (std::size_t i = 0; i < ns; ++i)
    if (model.segments[i].is_foot()) gravity[i] = still_reading(*nodes[i], cal.static_window);
  return gravity;
}

StanceTiltReport correct_stance_tilt(const BodyModel& model, const BodyCalibration& cal,
                                     const std::vector<const NodeSeries*>& nodes,
                                     SegmentOrientationTable& seg, const StanceTiltOptions& opt) {
  StanceTiltReport rep;
  const std::size_t ns = model.segments.size();
  if (nodes.size() != ns || cal.segments.size() != ns || seg.quats.size() != ns)
    throw BodyError(fmt::format(
        "correct_stance_tilt: {} nodes, {} calibrated segments, {} table segments, {} model "
        "segments",
        nodes.size(), cal.segments.size(), seg.quats.size(), ns));
  StanceTilt tilt(model, cal, stance_still_gravity(model, cal, nodes), opt);
  for (std::size_t f : tilt.feet()) rep.feet.push_back(model.segments[f].name);
  rep.segments = tilt.corrected_segments();
  std::size_t n = seg.size();
  for (std::size_t i = 0; i < ns; ++i) {
    n = std::min(n, seg.quats[i].size());
    n = std::min({n, nodes[i]->gyr.size(), nodes[i]->acc.size()});
  }
  if (tilt.feet().empty() || !(opt.time_constant_s > 0) || n == 0) {
    rep.stance_share.assign(rep.feet.size(), 0.0);
    return rep;
  }
  std::vector<Quatd> q(ns);
  std::vector<Vec3> gyr(ns), acc(ns);
  double sum_sq = 0;
  for (std::size_t k = 0; k < n; ++k) {
    for (std::size_t i = 0; i < ns; ++i) {
      q[i] = seg.quats[i][k];
      gyr[i] = nodes[i]->gyr[k];
      acc[i] = nodes[i]->acc[k];
    }
    const double a = tilt.update(k == 0 ? 0.0 : seg.time_s[k] - seg.time_s[k - 1], q, gyr, acc);
    for (std::size_t i = 0; i < ns; ++i) seg.quats[i][k] = q[i];
    sum_sq += a * a;
    rep.max_deg = std::max(rep.max_deg, a * math::kDegPerRad);
  }
  for (std::size_t c : tilt.stance_samples())
    rep.stance_share.push_back(static_cast<double>(c) / static_cast<double>(n));
  rep.rms_deg = std::sqrt(sum_sq / static_cast<double>(n)) * math::kDegPerRad;
  return rep;
}

}  // namespace mimu::body
