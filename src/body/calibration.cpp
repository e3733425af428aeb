#include "mimu/body/calibration.hpp"
#include "mimu/math/units.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <numbers>

namespace mimu::body {
namespace {

using nlohmann::json;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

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

namespace {

// Rotation of segment i about the vertical that brings its anterior axis onto
// `target` heading, at the node orientation q (the per-node heading of the
// N-pose).
double heading_offset_for(const Quatd& q_sensor, const Quatd& q_sis, double target) {
  const Vec3 x = math::rotate<double>(math::quat_multiply<double>(q_sensor, q_sis), Vec3::UnitX());
  return std::remainder(target - std::atan2(x.y(), x.x()), 2 * std::numbers::pi);
}

void reset_static_headings(const std::vector<const NodeSeries*>& nodes, BodyCalibration& cal) {
  std::vector<Quatd> q;
  for (const NodeSeries* n : nodes)
    q.push_back(mean_quat(*n, window_span(*n, cal.static_window, "static")));
  const Vec3 x0 = math::rotate<double>(
      math::quat_multiply<double>(q[0], cal.segments[0].q_segment_in_sensor), Vec3::UnitX());
  const double target = std::atan2(x0.y(), x0.x());
  for (std::size_t i = 0; i < q.size(); ++i)
    cal.segments[i].heading_offset_rad =
        heading_offset_for(q[i], cal.segments[i].q_segment_in_sensor, target);
}

// Any unit vector perpendicular to y (the sensor axis most perpendicular to it,
// made exactly so): a placeholder anterior axis until a functional one is found.
Vec3 any_perpendicular(const Vec3& y) {
  Vec3 best = Vec3::UnitX();
  for (int a = 0; a < 3; ++a)
    if (std::abs(y[a]) < std::abs(y.dot(best))) best = Vec3::Unit(a);
  return (best - best.dot(y) * y).normalized();
}

Vec3 unit_from_angles(double phi, double theta) {
  return {std::cos(phi) * std::cos(theta), std::cos(phi) * std::sin(theta), std::sin(phi)};
}

}  // namespace

std::vector<Vec3> lowpass_zero_phase(const std::vector<Vec3>& x, double rate_hz, double cutoff_hz) {
  if (x.size() < 3 || !(cutoff_hz > 0) || cutoff_hz >= 0.45 * rate_hz) return x;
  // Bilinear second-order Butterworth (RBJ form, Q = 1/sqrt 2).
  const double w0 = 2 * std::numbers::pi * cutoff_hz / rate_hz;
  const double alpha = std::sin(w0) / std::sqrt(2.0), c = std::cos(w0), a0 = 1 + alpha;
  const double b0 = (1 - c) / 2 / a0, b1 = (1 - c) / a0, b2 = b0;
  const double a1 = -2 * c / a0, a2 = (1 - alpha) / a0;
  auto pass = [&](std::vector<Vec3>& v) {
    Vec3 x1 = v.front(), x2 = v.front(), y1 = v.front(), y2 = v.front();  // start at rest
    for (Vec3& s : v) {
      const Vec3 y = b0 * s + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
      x2 = x1;
      x1 = s;
      y2 = y1;
      y1 = y;
      s = y;
    }
  };
  std::vector<Vec3> v = x;
  pass(v);
  std::reverse(v.begin(), v.end());
  pass(v);
  std::reverse(v.begin(), v.end());
  return v;
}

std::pair<Vec3, double> principal_axis(const std::vector<Vec3>& g) {
  Mat3 m = Mat3::Zero();
  for (const Vec3& v : g) m += v * v.transpose();
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(m);
  const double sum = eig.eigenvalues().sum();
  return {eig.eigenvectors().col(2).normalized(), sum > 0 ? eig.eigenvalues()[2] / sum : 0.0};
}

HingeFit fit_hinge_axis(const std::vector<Vec3>& g1, const std::vector<Vec3>& g2, const Vec3& s1,
                        const Vec3& s2) {
  const std::size_t n = std::min(g1.size(), g2.size());
  // Residual e_k = |g1k x j1| - |g2k x j2| and its gradient in (phi1, theta1,
  // phi2, theta2); d|g x j|/dj = (|g|^2 j - (g.j) g) / |g x j| for unit j.
  auto cost = [&](const Eigen::Vector4d& p, Eigen::Matrix4d* jtj, Eigen::Vector4d* jte) {
    const Vec3 j1 = unit_from_angles(p[0], p[1]), j2 = unit_from_angles(p[2], p[3]);
    const Vec3 d1p(-std::sin(p[0]) * std::cos(p[1]), -std::sin(p[0]) * std::sin(p[1]),
                   std::cos(p[0]));
    const Vec3 d1t(-std::cos(p[0]) * std::sin(p[1]), std::cos(p[0]) * std::cos(p[1]), 0);
    const Vec3 d2p(-std::sin(p[2]) * std::cos(p[3]), -std::sin(p[2]) * std::sin(p[3]),
                   std::cos(p[2]));
    const Vec3 d2t(-std::cos(p[2]) * std::sin(p[3]), std::cos(p[2]) * std::cos(p[3]), 0);
    double sum = 0;
    if (jtj != nullptr) {
      jtj->setZero();
      jte->setZero();
    }
    for (std::size_t k = 0; k < n; ++k) {
      const double n1 = g1[k].cross(j1).norm(), n2 = g2[k].cross(j2).norm();
      const double e = n1 - n2;
      sum += e * e;
      if (jtj == nullptr) continue;
      const Vec3 de1 =
          n1 > 1e-9 ? Vec3((g1[k].squaredNorm() * j1 - g1[k].dot(j1) * g1[k]) / n1) : Vec3::Zero();
      const Vec3 de2 =
          n2 > 1e-9 ? Vec3((g2[k].squaredNorm() * j2 - g2[k].dot(j2) * g2[k]) / n2) : Vec3::Zero();
      const Eigen::Vector4d J(de1.dot(d1p), de1.dot(d1t), -de2.dot(d2p), -de2.dot(d2t));
      *jtj += J * J.transpose();
      *jte += J * e;
    }
    return sum;
  };
  HingeFit best;
  double best_cost = std::numeric_limits<double>::infinity();
  {
    Eigen::Vector4d p(std::asin(std::clamp(s1.z(), -1.0, 1.0)), std::atan2(s1.y(), s1.x()),
                      std::asin(std::clamp(s2.z(), -1.0, 1.0)), std::atan2(s2.y(), s2.x()));
    double lambda = 1e-3, c = cost(p, nullptr, nullptr);
    for (int it = 0; it < 60; ++it) {
      Eigen::Matrix4d jtj;
      Eigen::Vector4d jte;
      cost(p, &jtj, &jte);
      bool improved = false;
      for (int tries = 0; tries < 8 && !improved; ++tries) {
        Eigen::Matrix4d a = jtj;
        a.diagonal() *= 1 + lambda;
        a.diagonal().array() += 1e-12;
        const Eigen::Vector4d step = a.ldlt().solve(-jte);
        const double cn = cost(p + step, nullptr, nullptr);
        if (cn < c) {
          const double rel = (c - cn) / std::max(c, 1e-30);
          p += step;
          c = cn;
          lambda = std::max(lambda / 3, 1e-9);
          improved = true;
          if (rel < 1e-10) it = 1000;
        } else {
          lambda *= 10;
        }
      }
      if (!improved) break;
    }
    if (c < best_cost) {
      best_cost = c;
      best.j1 = unit_from_angles(p[0], p[1]);
      best.j2 = unit_from_angles(p[2], p[3]);
    }
  }
  best.residual_dps = n > 0 ? std::sqrt(best_cost / static_cast<double>(n)) * math::kDegPerRad : 0;
  return best;
}

HingeFit fit_hinge_axis_perpendicular(const std::vector<Vec3>& g1, const std::vector<Vec3>& g2,
                                      const Vec3& y1, const Vec3& y2) {
  const std::size_t n = std::min(g1.size(), g2.size());
  // An orthonormal pair spanning the plane perpendicular to y: j(t) = cos t
  // e1 + sin t e2; an axis is a line, so t in [0, pi) covers it.
  auto plane = [](const Vec3& y) {
    const Vec3 e1 = any_perpendicular(y);
    return std::pair<Vec3, Vec3>(e1, y.cross(e1));
  };
  const std::pair<Vec3, Vec3> p1 = plane(y1.normalized()), p2 = plane(y2.normalized());
  auto axis = [](const std::pair<Vec3, Vec3>& e, double t) {
    return Vec3(std::cos(t) * e.first + std::sin(t) * e.second);
  };
  auto cost = [&](double t1, double t2) {
    const Vec3 j1 = axis(p1, t1), j2 = axis(p2, t2);
    double sum = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const double e = g1[k].cross(j1).norm() - g2[k].cross(j2).norm();
      sum += e * e;
    }
    return sum;
  };
  constexpr int kGrid = 60;  // 3 deg
  const double step = std::numbers::pi / kGrid;
  double best = std::numeric_limits<double>::infinity(), t1 = 0, t2 = 0;
  for (int i = 0; i < kGrid; ++i)
    for (int k = 0; k < kGrid; ++k) {
      const double c = cost(i * step, k * step);
      if (c < best) {
        best = c;
        t1 = i * step;
        t2 = k * step;
      }
    }
  // Pattern search down to 0.01 deg.
  for (double h = step / 2; h > 1.7e-4;) {
    bool moved = false;
    const std::pair<double, double> moves[] = {{h, 0.0}, {-h, 0.0}, {0.0, h}, {0.0, -h}};
    for (const auto& [d1, d2] : moves) {
      const double c = cost(t1 + d1, t2 + d2);
      if (c < best) {
        best = c;
        t1 += d1;
        t2 += d2;
        moved = true;
      }
    }
    if (!moved) h /= 2;
  }
  HingeFit fit;
  fit.j1 = axis(p1, t1);
  fit.j2 = axis(p2, t2);
  fit.residual_dps = n > 0 ? std::sqrt(best / static_cast<double>(n)) * math::kDegPerRad : 0;
  return fit;
}

BodyCalibration calibrate_static(const BodyModel& model,
                                 const std::vector<const NodeSeries*>& nodes, TimeWindow window,
                                 const CalibrationOptions& opt) {
  if (nodes.size() != model.segments.size())
    throw BodyError(fmt::format("calibrate_static: {} nodes for the {} segments of '{}'",
                                nodes.size(), model.segments.size(), model.name));
  const std::size_t n = nodes.size();
  BodyCalibration cal;
  cal.model = model.name;
  cal.method = "static";
  cal.static_window = window;
  for (std::size_t i = 0; i < n; ++i) {
    const NodeSeries& node = *nodes[i];
    const Segment& seg = model.segments[i];
    const Span s = window_span(node, window, "static");
    const Vec3 f = mean_of(node.acc, s);
    double gyr2 = 0, acc2 = 0;
    for (std::size_t k = s.begin; k < s.end; ++k) {
      gyr2 += node.gyr[k].squaredNorm();
      acc2 += (node.acc[k] - f).squaredNorm();
    }
    const double count = static_cast<double>(s.end - s.begin);
    const double gyr_rms = std::sqrt(gyr2 / count) * math::kDegPerRad,
                 acc_spread = std::sqrt(acc2 / count);
    if (gyr_rms > opt.max_rest_gyro_dps || acc_spread > opt.max_rest_acc_spread || f.norm() < 5.0)
      throw BodyError(fmt::format(
          "static window [{:g}, {:g}] s is not a rest at node '{}' (segment '{}'): gyro RMS "
          "{:.1f} deg/s (limit {:g}), accelerometer spread {:.2f} m/s^2 (limit {:g}), mean "
          "specific force {:.2f} m/s^2; pick a window of quiet standing (--static FROM:TO)",
          window.from_s, window.to_s, node.name, seg.name, gyr_rms, opt.max_rest_gyro_dps,
          acc_spread, opt.max_rest_acc_spread, f.norm()));
    const Vec3 y = f.normalized();
    SegmentCalibration sc;
    sc.segment = seg.name;
    sc.node = seg.node;
    Vec3 x;
    if (seg.has_node_axes) {
      x = seg.node_anterior - seg.node_anterior.dot(y) * y;
      if (x.norm() < 0.2)
        throw BodyError(fmt::format(
            "{}: segment '{}': node_axes.anterior is {:.0f} deg from vertical in the static "
            "pose: the nominal strapping does not fit node '{}' (check node_axes)",
            model.source, seg.name,
            std::acos(std::min(1.0, std::abs(seg.node_anterior.dot(y)))) * math::kDegPerRad,
            node.name));
      x.normalize();
      sc.frame_source = "nominal";
      if (seg.node_superior.dot(y) < std::cos(45.0 / math::kDegPerRad))
        cal.warnings.push_back(fmt::format(
            "segment '{}': gravity is {:.0f} deg from node_axes.superior in the static pose",
            seg.name,
            std::acos(std::clamp(seg.node_superior.dot(y), -1.0, 1.0)) * math::kDegPerRad));
    } else {
      x = any_perpendicular(y);
      sc.frame_source = "gravity only";
    }
    sc.q_segment_in_sensor = frame_quat(x, y, x.cross(y));
    cal.segments.push_back(sc);
  }
  reset_static_headings(nodes, cal);
  return cal;
}

void require_complete(const BodyCalibration& cal) {
  std::vector<std::string> open;
  for (const auto& s : cal.segments)
    if (s.frame_source == "gravity only") open.push_back(s.segment);
  if (!open.empty())
    throw BodyError(fmt::format(
        "the anterior axis of segment(s) {} is unknown: they have no node_axes in the model "
        "and no functional axis (give node_axes, or --functional FROM:TO over movement of "
        "their hinge joints: knee, ankle, elbow)",
        fmt::join(open, ", ")));
}

void calibrate_functional(const BodyModel& model, const std::vector<const NodeSeries*>& nodes,
                          TimeWindow window, BodyCalibration& cal, const CalibrationOptions& opt) {
  const std::size_t n = nodes.size();
  if (n != model.segments.size() || cal.segments.size() != n)
    throw BodyError("calibrate_functional: nodes, model and calibration do not match");
  std::vector<Vec3> bias(n);
  for (std::size_t i = 0; i < n; ++i)
    bias[i] = mean_of(nodes[i]->gyr, window_span(*nodes[i], cal.static_window, "static"));
  std::vector<Vec3> z_axis(n, Vec3::Zero());  // functional z per segment, once found
  std::vector<std::string> z_from(n);
  // Knees and elbows first: their flexion fixes the absolute sign; ankles
  // then take the shank's.
  std::vector<int> order;
  for (int pass = 0; pass < 2; ++pass)
    for (int c : model.joints()) {
      const JointType t = model.segments[static_cast<std::size_t>(c)].joint_type;
      const bool first = t == JointType::kKnee || t == JointType::kElbow;
      if ((pass == 0 && first) || (pass == 1 && t == JointType::kAnkle)) order.push_back(c);
    }
  for (int c : order) {
    const Segment& seg = model.segments[static_cast<std::size_t>(c)];
    const std::size_t ci = static_cast<std::size_t>(c), pi = static_cast<std::size_t>(seg.parent);
    const NodeSeries& child = *nodes[ci];
    const NodeSeries& parent = *nodes[pi];
    const Span s = window_span(child, window, "functional");
    const std::size_t end = std::min(s.end, parent.size());
    if (end <= s.begin + 10) continue;
    std::vector<Vec3> g1, g2;
    for (std::size_t k = s.begin; k < end; ++k) {
      g1.push_back(parent.gyr[k] - bias[pi]);
      g2.push_back(child.gyr[k] - bias[ci]);
    }
    g1 = lowpass_zero_phase(g1, child.rate_hz, opt.lowpass_hz);
    g2 = lowpass_zero_phase(g2, child.rate_hz, opt.lowpass_hz);
    // Band-limited: about 100 Hz is plenty for the fit.
    const std::size_t stride =
        std::max<std::size_t>(1, static_cast<std::size_t>(child.rate_hz / 100.0));
    if (stride > 1) {
      std::vector<Vec3> d1, d2;
      for (std::size_t k = 0; k < g1.size(); k += stride) {
        d1.push_back(g1[k]);
        d2.push_back(g2[k]);
      }
      g1.swap(d1);
      g2.swap(d2);
    }
    const Vec3 y1 = math::rotation_matrix<double>(cal.segments[pi].q_segment_in_sensor).col(1);
    const Vec3 y2 = math::rotation_matrix<double>(cal.segments[ci].q_segment_in_sensor).col(1);
    HingeFit fit;
    if (seg.joint_type == JointType::kAnkle) {
      // The ankle is no clean hinge (its talocrural axis is oblique, the foot
      // also inverts; a hinge fit lands 31-36 deg from qmt's hand-tuned foot
      // frames): the foot's own principal rate axis is steadier. Taken
      // perpendicular to each segment's long axis (the foot's: its vertical
      // in the N-pose), as the ISB z is: the turning of the whole leg about
      // it in gait (the pelvis' rotation, the hip's axial rotation) otherwise
      // tilts the foot's axis by 6 deg on the simulator.
      auto across = [](const std::vector<Vec3>& g, const Vec3& y) {
        std::vector<Vec3> out;
        out.reserve(g.size());
        for (const Vec3& v : g) out.push_back(v - v.dot(y) * y);
        return out;
      };
      fit.j1 = principal_axis(across(g1, y1)).first;
      fit.j2 = principal_axis(across(g2, y2)).first;
      double e = 0;
      for (std::size_t k = 0; k < g1.size(); ++k) {
        const double d = g1[k].cross(fit.j1).norm() - g2[k].cross(fit.j2).norm();
        e += d * d;
      }
      fit.residual_dps = std::sqrt(e / static_cast<double>(g1.size())) * math::kDegPerRad;
    } else {
      // Knee, elbow: the flexion axis perpendicular to both long axes (the
      // static superior axes).
      fit = fit_hinge_axis_perpendicular(g1, g2, y1, y2);
    }
    // Relative sign. Knee and elbow: the joint bends one way, so of the four
    // sign pairs the right one gives a flexion (from the segments' tilts
    // about the axis, heading-free) that stays above about zero and reaches
    // far: largest P95 - |P5|. Ankle: the foot swings with the shank, so the
    // two axis rates correlate positively.
    const Mat3 rp0 = math::rotation_matrix<double>(cal.segments[pi].q_segment_in_sensor);
    const Mat3 rc0 = math::rotation_matrix<double>(cal.segments[ci].q_segment_in_sensor);
    auto tilt = [](const Quatd& q, const Mat3& r, const Vec3& z) {
      const Vec3 up = math::rotate_inverse<double>(q, Vec3::UnitZ());
      Vec3 y = r.col(1) - r.col(1).dot(z) * z;
      y.normalize();
      const Vec3 x = y.cross(z);
      return std::atan2(up.dot(x), up.dot(y));
    };
    const double k_sign = seg.joint_type == JointType::kKnee ? -1 : 1;
    double abs_sign_hint = 0;  // +1: keep both, -1: flip both (knee/elbow)
    if (seg.joint_type == JointType::kAnkle) {
      double c12 = 0;
      for (std::size_t k = 0; k < g1.size(); ++k) c12 += fit.j1.dot(g1[k]) * fit.j2.dot(g2[k]);
      if (c12 < 0) fit.j2 = -fit.j2;
    } else {
      std::vector<double> ap, ac;
      for (std::size_t k = s.begin; k < end; k += stride) {
        ap.push_back(tilt(parent.quat[k], rp0, fit.j1));
        ac.push_back(tilt(child.quat[k], rc0, fit.j2));
      }
      double best = -1e9;
      int best_sp = 1, best_sc = 1;
      for (int sp : {1, -1})
        for (int sc : {1, -1}) {
          std::vector<double> f(ap.size());
          for (std::size_t k = 0; k < ap.size(); ++k)
            f[k] = k_sign * (sc * ac[k] - sp * ap[k]) * math::kDegPerRad;
          std::sort(f.begin(), f.end());
          const double p5 = f[f.size() / 20], p95 = f[f.size() * 19 / 20];
          const double score = p95 - std::abs(p5);
          if (score > best) {
            best = score;
            best_sp = sp;
            best_sc = sc;
          }
        }
      if (best_sp != best_sc) fit.j2 = -fit.j2;
      abs_sign_hint = best_sp;
    }
    double rate2 = 0;
    for (std::size_t k = 0; k < g1.size(); ++k) {
      const double r = fit.j2.dot(g2[k]) - fit.j1.dot(g1[k]);
      rate2 += r * r;
    }
    const double rate_dps = std::sqrt(rate2 / static_cast<double>(g1.size())) * math::kDegPerRad;
    const double share = 1 - std::pow(fit.residual_dps / std::max(rate_dps, 1e-9), 2);
    // Absolute sign: the nominal strapping where there is one, else the
    // one-way bending above (knee and elbow), else the shank's (ankle).
    double sign = 0;
    if (z_axis[pi].norm() > 0) {
      sign = fit.j1.dot(z_axis[pi]) >= 0 ? 1 : -1;
    } else if (seg.joint_type != JointType::kAnkle) {
      const bool have_nominal = model.segments[pi].has_node_axes || seg.has_node_axes;
      if (have_nominal) {
        const Vec3 zn =
            model.segments[pi].has_node_axes
                ? Vec3(model.segments[pi].node_anterior.cross(model.segments[pi].node_superior))
                : Vec3(seg.node_anterior.cross(seg.node_superior));
        const Vec3 j = model.segments[pi].has_node_axes ? fit.j1 : fit.j2;
        sign = j.dot(zn) >= 0 ? 1 : -1;
      } else {
        sign = abs_sign_hint;
      }
    } else if (model.segments[pi].has_node_axes || seg.has_node_axes) {
      const Vec3 zn =
          seg.has_node_axes
              ? Vec3(seg.node_anterior.cross(seg.node_superior))
              : Vec3(model.segments[pi].node_anterior.cross(model.segments[pi].node_superior));
      const Vec3 j = seg.has_node_axes ? fit.j2 : fit.j1;
      sign = j.dot(zn) >= 0 ? 1 : -1;
    }
    if (sign == 0) {
      cal.warnings.push_back(fmt::format(
          "joint '{}': no sign for the functional axis (the parent's axis is unknown and there "
          "are no node_axes); skipped",
          seg.joint));
      continue;
    }
    fit.j1 *= sign;
    fit.j2 *= sign;
    // Checks, per segment.
    const std::string what = fmt::format("joint '{}'", seg.joint);
    if (rate_dps < opt.min_excitation_dps) {
      const std::string msg = fmt::format(
          "{}: too little flexion in the functional window [{:g}, {:g}] s: {:.1f} deg/s RMS "
          "(below {:g} Hz; at least {:g} needed)",
          what, window.from_s, window.to_s, rate_dps, opt.lowpass_hz, opt.min_excitation_dps);
      if (!model.segments[pi].has_node_axes || !seg.has_node_axes) throw BodyError(msg);
      cal.warnings.push_back(msg + "; the nominal frames are kept");
      continue;
    }
    if (fit.residual_dps > opt.warn_residual_ratio * rate_dps)
      cal.warnings.push_back(
          fmt::format("{}: poor hinge fit, residual {:.1f} deg/s for {:.1f} deg/s of flexion", what,
                      fit.residual_dps, rate_dps));
    const std::pair<std::size_t, Vec3> parts[] = {{pi, fit.j1}, {ci, fit.j2}};
    for (const auto& [i, j] : parts) {
      SegmentCalibration& sc = cal.segments[i];
      if (z_axis[i].norm() > 0) continue;  // a knee's shank axis beats the ankle's
      // With a shared heading the foot takes the shank's knee axis through
      // the N-pose (below), where the two frames are parallel: the knee is a
      // clean hinge, while the foot's own principal rate axis in gait mixes
      // in its inversion and rotation, in running 7 deg about its long axis
      // on the simulator (the true rates' principal axis is as far off).
      if (opt.common_heading && seg.joint_type == JointType::kAnkle && i == ci &&
          z_axis[pi].norm() > 0)
        continue;
      const Mat3 r = math::rotation_matrix<double>(sc.q_segment_in_sensor);
      const double angle = std::acos(std::min(1.0, std::abs(j.dot(r.col(1))))) * math::kDegPerRad;
      if (angle < opt.min_axis_angle_deg)
        throw BodyError(fmt::format(
            "{}: the functional axis on segment '{}' is only {:.0f} deg from its long axis "
            "(at least {:g} expected; residual {:.1f} deg/s, flexion {:.1f} deg/s): the window "
            "[{:g}, {:g}] s has no clean flexion of this joint",
            what, sc.segment, angle, opt.min_axis_angle_deg, fit.residual_dps, rate_dps,
            window.from_s, window.to_s));
      if (angle < opt.warn_axis_angle_deg)
        cal.warnings.push_back(
            fmt::format("{}: the functional axis on segment '{}' is {:.0f} deg "
                        "from its long axis",
                        what, sc.segment, angle));
      Vec3 y = r.col(1) - r.col(1).dot(j) * j;
      y.normalize();
      sc.q_segment_in_sensor = frame_quat(y.cross(j), y, j);
      sc.functional = true;
      sc.functional_share = share;
      sc.functional_rate_dps = rate_dps;
      sc.axis_angle_deg = angle;
      sc.frame_source = fmt::format("functional ({})", seg.joint);
      z_axis[i] = j;
    }
  }
  // A segment carrying both hips (the pelvis) without a hinge of its own or
  // nominal axes: its mediolateral axis from the gait's sideways sway. In
  // walking the body's centre of mass moves over the stance foot once per
  // stride (Kuo 2007, "The six determinants of gait and the inverted
  // pendulum analogy: a dynamic walking perspective", Human Movement Science
  // 26(4):617-656), so the pelvis' horizontal acceleration at the stride
  // frequency (the odd harmonics) is mediolateral, while the forward and
  // vertical ones repeat every step (even harmonics; Menz, Lord, Fitzpatrick
  // 2003, "Acceleration patterns of the head and pelvis when walking on
  // level and irregular surfaces", Gait & Posture 18(1):35-46). The right
  // minus the left hip's flexion rate has only odd harmonics and is most
  // negative at right mid-stance, when the pelvis is furthest right and so
  // accelerates to the left: their covariance with the pelvis' free
  // acceleration (gravity removed with the node's inclination, heading-free)
  // points right. Needed in 6D, where no shared heading carries the thighs'
  // axes to the pelvis (9D: below).
  if (!opt.common_heading)
    for (std::size_t i = 0; i < n; ++i) {
      if (z_axis[i].norm() > 0) continue;
      int right = -1, left = -1;
      for (std::size_t c = 0; c < n; ++c) {
        const Segment& cs = model.segments[c];
        if (cs.parent != static_cast<int>(i) || cs.joint_type != JointType::kHip ||
            z_axis[c].norm() == 0)
          continue;
        if (cs.side == Side::kRight) right = static_cast<int>(c);
        if (cs.side == Side::kLeft) left = static_cast<int>(c);
      }
      if (right < 0 || left < 0) continue;
      const NodeSeries& pn = *nodes[i];
      const NodeSeries& rn = *nodes[static_cast<std::size_t>(right)];
      const NodeSeries& ln = *nodes[static_cast<std::size_t>(left)];
      const Span s = window_span(pn, window, "functional");
      const std::size_t end = std::min({s.end, rn.size(), ln.size()});
      if (end <= s.begin + 10) continue;
      const double g = mean_of(pn.acc, window_span(pn, cal.static_window, "static")).norm();
      const Vec3 zr = z_axis[static_cast<std::size_t>(right)];
      const Vec3 zl = z_axis[static_cast<std::size_t>(left)];
      std::vector<Vec3> acc, alt;
      for (std::size_t k = s.begin; k < end; ++k) {
        acc.push_back(pn.acc[k] - g * math::rotate_inverse<double>(pn.quat[k], Vec3::UnitZ()));
        alt.emplace_back(zr.dot(rn.gyr[k] - bias[static_cast<std::size_t>(right)]) -
                             zl.dot(ln.gyr[k] - bias[static_cast<std::size_t>(left)]),
                         0, 0);
      }
      acc = lowpass_zero_phase(acc, pn.rate_hz, opt.lowpass_hz);
      alt = lowpass_zero_phase(alt, pn.rate_hz, opt.lowpass_hz);
      SegmentCalibration& sc = cal.segments[i];
      const Vec3 y = math::rotation_matrix<double>(sc.q_segment_in_sensor).col(1);
      Vec3 cov = Vec3::Zero();
      double alt2 = 0;
      for (std::size_t k = 0; k < acc.size(); ++k) {
        cov += alt[k].x() * (acc[k] - acc[k].dot(y) * y);
        alt2 += alt[k].x() * alt[k].x();
      }
      // m/s^2 of sway per rad/s of alternation: none means no gait.
      if (alt2 <= 0 || cov.norm() / alt2 < 1e-3) {
        cal.warnings.push_back(fmt::format(
            "segment '{}': no sideways sway of gait in the functional window [{:g}, {:g}] s; "
            "its anterior axis is unknown",
            sc.segment, window.from_s, window.to_s));
        continue;
      }
      Vec3 z = cov.normalized();
      // A nominal strapping, where there is one, gives the sign (the line is
      // the sway's).
      const Segment& ps = model.segments[i];
      if (ps.has_node_axes && z.dot(ps.node_anterior.cross(ps.node_superior)) < 0) z = -z;
      sc.q_segment_in_sensor = frame_quat(y.cross(z), y, z);
      sc.functional = true;
      sc.axis_angle_deg = 90;
      sc.frame_source = fmt::format("functional (gait sway against {} and {})",
                                    model.segments[static_cast<std::size_t>(right)].joint,
                                    model.segments[static_cast<std::size_t>(left)].joint);
      z_axis[i] = z;
    }
  if (opt.common_heading) {
    std::vector<Quatd> q;
    for (const NodeSeries* nd : nodes)
      q.push_back(mean_quat(*nd, window_span(*nd, cal.static_window, "static")));
    const std::vector<Vec3> found = z_axis;
    for (std::size_t i = 0; i < n; ++i) {
      if (found[i].norm() > 0) continue;
      Vec3 sum = Vec3::Zero();
      std::vector<std::string> from;
      for (std::size_t j = 0; j < n; ++j) {
        const bool neighbour = model.segments[j].parent == static_cast<int>(i) ||
                               model.segments[i].parent == static_cast<int>(j);
        if (!neighbour || found[j].norm() == 0) continue;
        // z_j in ENU, then in node i's frame.
        sum += math::rotate_inverse<double>(q[i], math::rotate<double>(q[j], found[j]));
        from.push_back(model.segments[j].name);
      }
      if (from.empty()) continue;
      SegmentCalibration& sc = cal.segments[i];
      const Mat3 r = math::rotation_matrix<double>(sc.q_segment_in_sensor);
      const Vec3 j = sum.normalized();
      Vec3 y = r.col(1) - r.col(1).dot(j) * j;
      if (y.norm() < 0.5) continue;
      y.normalize();
      sc.q_segment_in_sensor = frame_quat(y.cross(j), y, j);
      sc.functional = true;
      sc.axis_angle_deg = std::acos(std::min(1.0, std::abs(j.dot(r.col(1))))) * math::kDegPerRad;
      sc.frame_source =
          fmt::format("functional (from {} through the N-pose)", fmt::join(from, ", "));
    }
  }
  cal.method = "static+functional";
  cal.functional_window = window;
  reset_static_headings(nodes, cal);
}

json to_json(const BodyCalibration& cal) {
  json j;
  j["model"] = cal.model;
  j["method"] = cal.method;
  if (!cal.fusion.empty()) j["fusion"] = cal.fusion;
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
    e["heading_offset_deg"] = s.heading_offset_rad * math::kDegPerRad;
    e["functional"] = s.functional;
    if (!s.frame_source.empty()) e["frame_source"] = s.frame_source;
    if (s.functional) e["axis_to_long_axis_deg"] = s.axis_angle_deg;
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
  if (j.contains("fusion")) cal.fusion = string(j, "", "fusion");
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
          number(e.at("heading_offset_deg"), w + "heading_offset_deg") / math::kDegPerRad;
    if (e.contains("functional")) {
      if (!e.at("functional").is_boolean()) fail(w + "functional", "expected true or false");
      s.functional = e.at("functional").get<bool>();
    }
    if (e.contains("frame_source")) s.frame_source = string(e, w, "frame_source");
    if (e.contains("axis_to_long_axis_deg"))
      s.axis_angle_deg = number(e.at("axis_to_long_axis_deg"), w + "axis_to_long_axis_deg");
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
