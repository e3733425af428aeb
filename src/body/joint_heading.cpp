#include "mimu/body/joint_heading.hpp"
#include "mimu/math/units.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace mimu::body {
namespace {

using Vec3 = Eigen::Vector3d;

Quatd about_vertical(double a) {
  return Quatd(std::cos(0.5 * a), 0, 0, std::sin(0.5 * a));
}

double heading_of(const Quatd& q) {
  const Vec3 x = math::rotate<double>(q, Vec3::UnitX());
  return std::atan2(x.y(), x.x());
}

}  // namespace

JointHeadingReport correct_joint_headings(const BodyModel& model, SegmentOrientationTable& seg,
                                          const JointHeadingOptions& opt) {
  JointHeadingReport rep;
  if (seg.size() < 2) return rep;
  for (int c : model.joints()) {
    const Segment& s = model.segments[static_cast<std::size_t>(c)];
    const bool hinge = s.joint_type == JointType::kKnee || s.joint_type == JointType::kAnkle ||
                       s.joint_type == JointType::kElbow;
    const bool free_joint = s.joint_type == JointType::kHip;
    const double tau = hinge ? opt.time_constant_s : opt.free_joint_time_constant_s;
    if (!(hinge || free_joint) || !(tau > 0)) continue;
    const auto& qp = seg.quats[static_cast<std::size_t>(s.parent)];
    auto& qc = seg.quats[static_cast<std::size_t>(c)];
    // The segment's subtree turns with it (the joints below keep their
    // relative headings): parents come before children in a model.
    std::vector<std::size_t> below;
    std::vector<bool> in(model.segments.size(), false);
    in[static_cast<std::size_t>(c)] = true;
    for (std::size_t d = static_cast<std::size_t>(c) + 1; d < model.segments.size(); ++d)
      if (model.segments[d].parent >= 0 && in[static_cast<std::size_t>(model.segments[d].parent)]) {
        in[d] = true;
        below.push_back(d);
      }
    auto apply = [&](std::size_t k, double a) {
      const Quatd r = about_vertical(a);
      qc[k] = math::quat_multiply<double>(r, qc[k]);
      for (std::size_t d : below) seg.quats[d][k] = math::quat_multiply<double>(r, seg.quats[d][k]);
    };
    double psi = 0, worst = 0;
    for (std::size_t k = 0; k < seg.size(); ++k) {
      const double dt = k == 0 ? 0.0 : seg.time_s[k] - seg.time_s[k - 1];
      const Vec3 zp = math::rotate<double>(qp[k], Vec3::UnitZ());
      const Vec3 zc = math::rotate<double>(math::quat_multiply<double>(about_vertical(psi), qc[k]),
                                           Vec3::UnitZ());
      const double hp = std::hypot(zp.x(), zp.y()), hc = std::hypot(zc.x(), zc.y());
      const double w = std::min(hp, hc);
      if (w > 0.1) {
        const double d = math::wrap_angle(std::atan2(zp.y(), zp.x()) - std::atan2(zc.y(), zc.x()));
        psi = math::wrap_angle(psi + std::min(1.0, dt / tau) * w * d);
      }
      apply(k, psi);
      worst = std::max(worst, std::abs(psi));
    }
    rep.joints.push_back(s.joint);
    rep.final_deg.push_back(psi * math::kDegPerRad);
    rep.max_abs_deg.push_back(worst * math::kDegPerRad);
  }
  return rep;
}

void reset_headings_at(SegmentOrientationTable& seg, double from_s, double to_s) {
  const auto b = static_cast<std::size_t>(
      std::lower_bound(seg.time_s.begin(), seg.time_s.end(), from_s) - seg.time_s.begin());
  const auto e = static_cast<std::size_t>(
      std::lower_bound(seg.time_s.begin(), seg.time_s.end(), to_s) - seg.time_s.begin());
  if (e <= b)
    throw BodyError(
        fmt::format("heading reset window [{:g}, {:g}] s: no samples (the recording "
                    "spans {:g}..{:g} s)",
                    from_s, to_s, seg.time_s.empty() ? 0.0 : seg.time_s.front(),
                    seg.time_s.empty() ? 0.0 : seg.time_s.back()));
  // Mean heading per segment over the window (circular mean).
  std::vector<double> mean(seg.quats.size());
  for (std::size_t i = 0; i < seg.quats.size(); ++i) {
    double sx = 0, sy = 0;
    for (std::size_t k = b; k < e; ++k) {
      const double h = heading_of(seg.quats[i][k]);
      sx += std::cos(h);
      sy += std::sin(h);
    }
    mean[i] = std::atan2(sy, sx);
  }
  for (std::size_t i = 1; i < seg.quats.size(); ++i) {
    const Quatd r = about_vertical(math::wrap_angle(mean[0] - mean[i]));
    for (auto& q : seg.quats[i]) q = math::quat_multiply<double>(r, q);
  }
}

}  // namespace mimu::body
