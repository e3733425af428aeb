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

// Largest heading step per sample the 2-DoF constraint's linearisation may
// ask for, rad: far from its solution the slope says little.
constexpr double kMaxStep = 0.5;

// The arm's swing in the horizontal plane of the thorax: exponentially
// weighted mean and covariance (time constant kSwingWindowS, a few strides)
// of the humerus' distal direction's anterior (x) and lateral (z) components
// while the arm hangs within 45 deg of the thorax's long axis. update()
// gives the swing's principal direction, from x towards z, once the swing is
// clear: at least 5 deg RMS, four times longer than wide, and within 60 deg
// of the sagittal plane (anything else is not the gait's swing: a reach, a
// lift).
constexpr double kSwingWindowS = 3.0;

struct ArmSwing {
  double w = 0, mx = 0, mz = 0, sxx = 0, sxz = 0, szz = 0;
  bool update(const Vec3& v, double dt, double& theta) {
    if (-v.y() < std::cos(45.0 / math::kDegPerRad) || !(dt > 0)) return false;
    const double a = std::min(1.0, dt / kSwingWindowS);
    w += a * (1 - w);
    mx += a * (v.x() - mx);
    mz += a * (v.z() - mz);
    sxx += a * (v.x() * v.x() - sxx);
    sxz += a * (v.x() * v.z() - sxz);
    szz += a * (v.z() * v.z() - szz);
    if (w < 0.9) return false;  // not yet a full window
    const double cxx = sxx - mx * mx, cxz = sxz - mx * mz, czz = szz - mz * mz;
    const double mean = 0.5 * (cxx + czz), dev = std::hypot(0.5 * (cxx - czz), cxz);
    const double l1 = mean + dev, l2 = mean - dev;
    if (l1 < std::pow(std::sin(3.0 / math::kDegPerRad), 2) || l1 < 4 * l2) return false;
    theta = 0.5 * std::atan2(2 * cxz, cxx - czz);
    return true;
  }
};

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
    const bool shoulder = s.joint_type == JointType::kShoulder;
    const double tau = hinge        ? opt.time_constant_s
                       : free_joint ? opt.free_joint_time_constant_s
                                    : opt.arm_swing_time_constant_s;
    // The elbow is two joints in one (humero-ulnar flexion, radio-ulnar
    // pronation about the forearm's long axis): the forearm's z turns with
    // pronation, so only the upper arm's z is the flexion axis, and the
    // constraint is that it stays perpendicular to the forearm's long axis.
    const bool two_dof = s.joint_type == JointType::kElbow;
    if (!(hinge || free_joint || shoulder) || !(tau > 0)) continue;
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
    if (shoulder) {
      ArmSwing swing;
      for (std::size_t k = 0; k < seg.size(); ++k) {
        const double dt = k == 0 ? 0.0 : seg.time_s[k] - seg.time_s[k - 1];
        const Quatd qk = math::quat_multiply<double>(about_vertical(psi), qc[k]);
        // The humerus' distal direction in the thorax frame.
        const Vec3 v =
            math::rotate_inverse<double>(qp[k], math::rotate<double>(qk, -Vec3::UnitY()));
        double theta = 0;
        if (swing.update(v, dt, theta))
          psi = math::wrap_angle(psi + std::min(1.0, dt / tau) * theta);
        // The upper arm turns about the vertical and back about its own long
        // axis: its long axis (and with it the arm's swing) turns, its frame
        // about the long axis stays where the static pose put it. The arm
        // below turns with it as one rigid body, as every heading correction
        // turns its subtree: the swing says nothing about the elbow, whose
        // angles stay those of the two sensors (the elbow's own constraint,
        // next, corrects their relative heading). Turning the upper arm
        // alone would measure the elbow's flexion about an axis psi off the
        // one its sensors share.
        const Quatd turned =
            math::quat_multiply<double>(math::quat_multiply<double>(about_vertical(psi), qc[k]),
                                        Quatd(std::cos(0.5 * psi), 0, -std::sin(0.5 * psi), 0));
        const Quatd r = math::quat_multiply<double>(turned, math::quat_conjugate<double>(qc[k]));
        qc[k] = turned;
        for (std::size_t d : below)
          seg.quats[d][k] = math::quat_multiply<double>(r, seg.quats[d][k]);
        worst = std::max(worst, std::abs(psi));
      }
      rep.joints.push_back(s.joint);
      rep.final_deg.push_back(psi * math::kDegPerRad);
      rep.max_abs_deg.push_back(worst * math::kDegPerRad);
      continue;
    }
    for (std::size_t k = 0; k < seg.size(); ++k) {
      const double dt = k == 0 ? 0.0 : seg.time_s[k] - seg.time_s[k - 1];
      const Vec3 zp = math::rotate<double>(qp[k], Vec3::UnitZ());
      const Quatd qk = math::quat_multiply<double>(about_vertical(psi), qc[k]);
      if (two_dof) {
        // Flexion axis (the upper arm's z) perpendicular to the forearm's
        // long axis y: e(psi) = zp . Rz(psi) yc = 0, one equation in psi,
        // with slope de/dpsi = zp . (up x yc). The step is the Gauss-Newton
        // one, weighted by that slope: nothing when the forearm hangs along
        // the vertical (its heading is then its pronation, which is free).
        const Vec3 yc = math::rotate<double>(qk, Vec3::UnitY());
        const double e = zp.dot(yc), g = zp.dot(Vec3::UnitZ().cross(yc));
        const double w = std::min(1.0, std::abs(g));
        if (w > 0.1) {
          const double d = std::clamp(-e / g, -kMaxStep, kMaxStep);
          psi = math::wrap_angle(psi + std::min(1.0, dt / tau) * w * d);
        }
      } else {
        const Vec3 zc = math::rotate<double>(qk, Vec3::UnitZ());
        const double hp = std::hypot(zp.x(), zp.y()), hc = std::hypot(zc.x(), zc.y());
        const double w = std::min(hp, hc);
        if (w > 0.1) {
          const double d =
              math::wrap_angle(std::atan2(zp.y(), zp.x()) - std::atan2(zc.y(), zc.x()));
          psi = math::wrap_angle(psi + std::min(1.0, dt / tau) * w * d);
        }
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
