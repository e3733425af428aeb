#include "mimu/calib/magnetometer_calibration.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "mimu/calib/inertial_calibration.hpp"
#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::calib {
namespace {
using Eigen::Matrix3d;
using Eigen::Vector3d;
using Eigen::Vector4d;

Matrix3d symmetric_from(const Eigen::VectorXd& x, Eigen::Index at) {
  Matrix3d k;
  k << x[at], x[at + 1], x[at + 2], x[at + 1], x[at + 3], x[at + 4], x[at + 2], x[at + 4],
      x[at + 5];
  return k;
}

double mean_of(const std::vector<double>& v) {
  double m = 0;
  for (double e : v) m += e;
  return v.empty() ? 0.0 : m / static_cast<double>(v.size());
}

double stddev(const std::vector<double>& v) {
  const double m = mean_of(v);
  double s = 0;
  for (double e : v) s += (e - m) * (e - m);
  return v.size() > 1 ? std::sqrt(s / static_cast<double>(v.size() - 1)) : 0.0;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

double rotation_angle_deg(const Matrix3d& r) {
  return std::acos(std::clamp((r.trace() - 1.0) / 2.0, -1.0, 1.0)) / math::kRadPerDeg;
}

/// At most `limit` evenly spaced points of v.
std::vector<Vector3d> thinned(const std::vector<Vector3d>& v, std::size_t limit) {
  const std::size_t stride = std::max<std::size_t>(1, v.size() / std::max<std::size_t>(limit, 10));
  std::vector<Vector3d> out;
  for (std::size_t i = 0; i < v.size(); i += stride) out.push_back(v[i]);
  return out;
}

/// R (rotation vector x[0..2]) and dip x[3] with u . R f = -sin d.
struct DipFit {
  Matrix3d r = Matrix3d::Identity();
  double dip_deg = 0, std_before_deg = 0, std_after_deg = 0, rcond = 0;
  std::vector<double> dips;  // per probe, after
};

DipFit fit_dip(const std::vector<Vector3d>& ups, const std::vector<Vector3d>& fields,
               const LmOptions& lm) {
  const auto n = static_cast<int>(ups.size());
  double sin_dip0 = 0;
  std::vector<double> before;
  for (int i = 0; i < n; ++i) {
    const auto u = static_cast<std::size_t>(i);
    sin_dip0 -= ups[u].dot(fields[u]);
    before.push_back(-std::asin(std::clamp(ups[u].dot(fields[u]), -1.0, 1.0)) / math::kRadPerDeg);
  }
  sin_dip0 /= n;
  auto g = [&](const Eigen::VectorXd& x, Eigen::VectorXd& res) {
    const Vector4d q = math::quat_from_rotation_vector<double>(Vector3d(x.head<3>()));
    const Matrix3d r = math::rotation_matrix<double>(q);
    for (int i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      res[i] = ups[u].dot(r * fields[u]) + std::sin(x[3]);
    }
  };
  Eigen::VectorXd y0(4);
  y0 << 0, 0, 0, std::asin(std::clamp(sin_dip0, -1.0, 1.0));
  const LmResult al = levenberg_marquardt(g, y0, n, lm);
  DipFit f;
  f.r = math::rotation_matrix<double>(
      math::quat_from_rotation_vector<double>(Vector3d(al.x.head<3>())));
  f.rcond = al.rcond;
  for (int i = 0; i < n; ++i) {
    const auto u = static_cast<std::size_t>(i);
    f.dips.push_back(-std::asin(std::clamp(ups[u].dot(f.r * fields[u]), -1.0, 1.0)) /
                     math::kRadPerDeg);
  }
  f.dip_deg = mean_of(f.dips);
  f.std_before_deg = stddev(before);
  f.std_after_deg = stddev(f.dips);
  return f;
}

/// The gyro cross-check: R_g (magnetometer -> gyro axes) and the gyro bias
/// with R_g f_j = dR_ij^T R_g f_i over pairs of readings 0.5 s apart, dR the
/// integrated rate (the field is fixed in the earth frame).
struct GyroCheck {
  Matrix3d r = Matrix3d::Identity();
  Vector3d bias = Vector3d::Zero();
  double residual_deg = 0;
  bool ok = false;
};

GyroCheck gyro_check(const std::vector<Vector3d>& w, const std::vector<std::size_t>& rows,
                     const std::vector<Vector3d>& dirs, double rate_hz, const Vector3d& bias0,
                     const LmOptions& lm) {
  GyroCheck c;
  const auto gap = static_cast<std::size_t>(std::max(1.0, std::round(0.5 * rate_hz)));
  std::vector<std::pair<std::size_t, std::size_t>> pairs;  // into rows
  for (std::size_t a = 0, b = 0; a < rows.size(); a = b) {
    b = a;
    while (b < rows.size() && rows[b] < rows[a] + gap) ++b;
    if (b >= rows.size() || rows[b] > rows[a] + 2 * gap) continue;
    pairs.emplace_back(a, b);
  }
  if (pairs.size() < 10) return c;
  const double dt = 1.0 / rate_hz;
  const auto m = static_cast<int>(3 * pairs.size());
  auto f = [&](const Eigen::VectorXd& x, Eigen::VectorXd& res) {
    const Matrix3d r = math::rotation_matrix<double>(
        math::quat_from_rotation_vector<double>(Vector3d(x.head<3>())));
    const Vector3d b = x.tail<3>();
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      const auto [i, j] = pairs[p];
      const Vector4d dq = integrate_rotation(w, rows[i], rows[j], dt, Matrix3d::Identity(), b);
      res.segment<3>(static_cast<Eigen::Index>(3 * p)) =
          r * dirs[j] - math::rotate_inverse<double>(dq, Vector3d(r * dirs[i]));
    }
  };
  Eigen::VectorXd x0(6);
  x0 << 0, 0, 0, bias0;
  const LmResult r = levenberg_marquardt(f, x0, m, lm);
  c.r = math::rotation_matrix<double>(
      math::quat_from_rotation_vector<double>(Vector3d(r.x.head<3>())));
  c.bias = r.x.tail<3>();
  // |a - b| of unit vectors is the angle (small).
  c.residual_deg = std::sqrt(2.0 * r.cost / static_cast<double>(pairs.size())) / math::kRadPerDeg;
  c.ok = true;
  return c;
}

}  // namespace

NormSpread norm_spread(const std::vector<Vector3d>& v) {
  NormSpread s;
  if (v.empty()) return s;
  std::vector<double> n;
  for (const auto& e : v) n.push_back(e.norm());
  s.min = *std::min_element(n.begin(), n.end());
  s.max = *std::max_element(n.begin(), n.end());
  s.mean = mean_of(n);
  s.std = stddev(n);
  return s;
}

double sphere_coverage(std::span<const Vector3d> directions) {
  constexpr int kBands = 10, kSectors = 20;
  std::vector<char> hit(kBands * kSectors, 0);
  for (const auto& d0 : directions) {
    const double n = d0.norm();
    if (!(n > 0) || !d0.allFinite()) continue;
    const Vector3d d = d0 / n;
    // Bands of equal height in z have equal area (Archimedes).
    const int band = std::clamp(static_cast<int>((d.z() + 1.0) * 0.5 * kBands), 0, kBands - 1);
    const double az = std::atan2(d.y(), d.x()) + std::numbers::pi;
    const int sector =
        std::clamp(static_cast<int>(az / (2 * std::numbers::pi) * kSectors), 0, kSectors - 1);
    hit[static_cast<std::size_t>(band * kSectors + sector)] = 1;
  }
  int count = 0;
  for (char h : hit) count += h;
  return static_cast<double>(count) / (kBands * kSectors);
}

void fit_ellipsoid(const std::vector<Vector3d>& pts, double& field, Matrix3d& k, Vector3d& b,
                   const LmOptions& lm_opt, int* iterations) {
  // 1. Algebraic ellipsoid: m^T A m + 2 v^T m = 1 (linear least squares;
  // valid while the origin lies inside the ellipsoid, i.e. hard iron smaller
  // than the field, as it must be for a usable sensor).
  const auto np = static_cast<Eigen::Index>(pts.size());
  if (np < 10) throw std::runtime_error("magnetometer calibration: fewer than 10 points to fit");
  Eigen::MatrixXd d(np, 9);
  for (Eigen::Index i = 0; i < np; ++i) {
    const Vector3d& p = pts[static_cast<std::size_t>(i)];
    d.row(i) << p.x() * p.x(), 2 * p.x() * p.y(), 2 * p.x() * p.z(), p.y() * p.y(),
        2 * p.y() * p.z(), p.z() * p.z(), 2 * p.x(), 2 * p.y(), 2 * p.z();
  }
  const Eigen::VectorXd sol = d.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(np));
  Matrix3d a = symmetric_from(sol, 0);
  const Vector3d v = sol.tail<3>();
  Eigen::SelfAdjointEigenSolver<Matrix3d> es(a);
  if (!sol.allFinite() || es.eigenvalues().minCoeff() <= 0)
    throw std::runtime_error(
        "magnetometer calibration: the readings do not lie on an ellipsoid (turn the node through "
        "more orientations, away from magnetic disturbances)");
  const Vector3d centre = -a.ldlt().solve(v);
  const double scale = 1.0 + centre.dot(a * centre);
  if (!(scale > 0))
    throw std::runtime_error(
        "magnetometer calibration: the readings do not lie on an ellipsoid around the hard iron");
  a /= scale;  // (m - c)^T A (m - c) = 1
  es.compute(a);
  // Semi-axes 1/sqrt(eig); keep their geometric mean unless a norm is given.
  const double volume_radius = std::pow(es.eigenvalues().prod(), -1.0 / 6.0);
  if (!(field > 0)) field = volume_radius;
  const Matrix3d k0 = field * es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
                      es.eigenvectors().transpose();
  // 2. Geometric refinement (Vasconcelos et al. 2011): |K (m - b)| = F per
  // sample, K symmetric (6) and b (3).
  Eigen::VectorXd x0(9);
  x0 << centre, k0(0, 0), k0(0, 1), k0(0, 2), k0(1, 1), k0(1, 2), k0(2, 2);
  const double f = field;
  auto fun = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
    const Matrix3d kk = symmetric_from(x, 3);
    for (Eigen::Index i = 0; i < np; ++i)
      r[i] = (kk * (pts[static_cast<std::size_t>(i)] - x.head<3>())).norm() - f;
  };
  const LmResult lm = levenberg_marquardt(fun, x0, static_cast<int>(np), lm_opt);
  b = lm.x.head<3>();
  k = symmetric_from(lm.x, 3);
  if (iterations) *iterations = lm.iterations;
}

std::vector<FieldSegment> field_segments(const std::vector<double>& t,
                                         const std::vector<double>& norm,
                                         const std::vector<double>& dip, double duration_s,
                                         const MagCalOptions& opt) {
  std::vector<FieldSegment> segs;
  const std::size_t n = t.size();
  if (n == 0) return segs;
  std::vector<std::size_t> starts{0};
  auto ref_of = [&](std::size_t a, std::size_t b, double& rn, double& rd) {
    rn = median_of(std::vector<double>(norm.begin() + static_cast<std::ptrdiff_t>(a),
                                       norm.begin() + static_cast<std::ptrdiff_t>(b)));
    rd = median_of(std::vector<double>(dip.begin() + static_cast<std::ptrdiff_t>(a),
                                       dip.begin() + static_cast<std::ptrdiff_t>(b)));
  };
  double rn = 0, rd = 0;
  ref_of(0, std::min<std::size_t>(n, 5), rn, rd);
  auto off = [&](std::size_t k) {
    return std::abs(norm[k] - rn) > opt.split_norm * rn ||
           std::abs(dip[k] - rd) > opt.split_dip_deg;
  };
  for (std::size_t k = starts.back() + 1; k < n; ++k) {
    if (!off(k)) continue;
    // A change that lasts: every probe from k on is off for split_min_s and
    // at least two probes.
    std::size_t e = k;
    while (e < n && off(e)) ++e;
    if (e - k >= 2 && t[e - 1] - t[k] >= opt.split_min_s) {
      starts.push_back(k);
      ref_of(k, e, rn, rd);
      k = e - 1;
    }
  }
  for (std::size_t s = 0; s < starts.size(); ++s) {
    const std::size_t a = starts[s], b = s + 1 < starts.size() ? starts[s + 1] : n;
    FieldSegment f;
    f.t_start_s = s == 0 ? 0.0 : 0.5 * (t[a - 1] + t[a]);
    f.t_end_s = s + 1 < starts.size() ? 0.5 * (t[b - 1] + t[b]) : duration_s;
    ref_of(a, b, f.norm_ut, f.dip_deg);
    segs.push_back(f);
  }
  return segs;
}

MagCalResult calibrate_magnetometer(std::span<const Vector3d> mag, std::span<const Vector3d> acc,
                                    std::span<const Vector3d> gyr, double rate_hz,
                                    const sensor::AxisCalibration& acc_cal,
                                    const MagCalOptions& opt) {
  if (mag.size() != acc.size() || (!gyr.empty() && gyr.size() != acc.size()))
    throw std::invalid_argument(
        "magnetometer calibration: magnetometer, accelerometer and gyroscope lengths differ");
  if (!(rate_hz > 0)) throw std::invalid_argument("magnetometer calibration: rate must be > 0");
  std::vector<Vector3d> all;
  std::vector<std::size_t> rows;  // index of each finite reading
  for (std::size_t i = 0; i < mag.size(); ++i)
    if (mag[i].allFinite()) {
      all.push_back(mag[i]);
      rows.push_back(i);
    }
  if (all.size() < 50)
    throw std::runtime_error(fmt::format(
        "magnetometer calibration: {} magnetometer samples, need at least 50", all.size()));
  const double duration = static_cast<double>(mag.size()) / rate_hz;
  MagCalResult res;
  res.samples = all.size();
  double field = opt.field_ut;
  Matrix3d k;
  Vector3d b;
  fit_ellipsoid(thinned(all, opt.max_fit_samples), field, k, b, opt.lm, &res.iterations);
  res.field_ut = field;
  res.soft_iron_inverse = k;

  // Field directions (soft and hard iron removed) and coverage.
  std::vector<Vector3d> dirs;
  for (const auto& m : all) dirs.push_back((k * (m - b)).normalized());
  res.coverage = sphere_coverage(dirs);
  if (res.coverage < opt.min_coverage)
    throw std::runtime_error(fmt::format(
        "magnetometer calibration refused: the recording's field directions cover {:.0f} % of "
        "the sphere, need {:.0f} %: sweep the node slowly through every orientation (turn it "
        "over, roll it on each axis, point each face up and down) and record again",
        100 * res.coverage, 100 * opt.min_coverage));

  // Held out: fit on alternate 5 s blocks, evaluate the norm on the others.
  {
    const auto block = static_cast<std::size_t>(std::max(1.0, 5.0 * rate_hz));
    std::vector<Vector3d> part[2];
    for (std::size_t i = 0; i < all.size(); ++i) part[(rows[i] / block) % 2].push_back(all[i]);
    std::vector<double> dev;
    for (int p = 0; p < 2; ++p) {
      if (part[p].size() < 50 || part[1 - p].size() < 50) continue;
      double f = field;
      Matrix3d kh;
      Vector3d bh;
      try {
        fit_ellipsoid(thinned(part[p], 5000), f, kh, bh, opt.lm);
      } catch (const std::runtime_error&) {
        dev.push_back(field);  // a half alone is no ellipsoid: as bad as it gets
        continue;
      }
      for (const auto& m : part[1 - p]) dev.push_back((kh * (m - bh)).norm() - f);
    }
    double s = 0;
    for (double e : dev) s += e * e;
    res.heldout_norm_std_ut = dev.empty() ? 0.0 : std::sqrt(s / static_cast<double>(dev.size()));
  }

  // Noise of one reading: second differences of consecutive readings
  // (x_{k+1} - 2 x_k + x_{k-1} has variance 6 sigma^2; the smooth motion
  // adds w^2 F dt^2, negligible at tens of Hz).
  {
    std::vector<double> d2;
    for (std::size_t i = 1; i + 1 < all.size(); ++i) {
      if (rows[i + 1] - rows[i] != rows[i] - rows[i - 1]) continue;
      const Vector3d dd = k * (all[i + 1] - 2 * all[i] + all[i - 1]);
      for (int c = 0; c < 3; ++c) d2.push_back(dd[c]);
    }
    double s = 0;
    for (double e : d2) s += e * e;
    res.noise_ut = d2.empty() ? 0.0 : std::sqrt(s / static_cast<double>(d2.size()) / 6.0);
  }

  // Static poses, when the recording has them (a sweep has none, and its
  // "initial rest" is motion: the detector refuses it).
  std::vector<Interval> statics;
  try {
    statics = detect_static(acc, gyr, rate_hz, opt.detection).intervals;
  } catch (const std::exception&) {
    statics.clear();
  }
  std::vector<Vector3d> pose_ups, pose_fields;
  std::vector<double> pose_t;
  for (const auto& iv : statics) {
    const Vector3d mm = interval_mean(mag, iv);
    if (!mm.allFinite()) continue;
    pose_ups.push_back(acc_cal.apply(interval_mean(acc, iv)).normalized());
    pose_fields.push_back((k * (mm - b)).normalized());
    pose_t.push_back(0.5 * static_cast<double>(iv.begin + iv.end) / rate_hz);
  }
  res.poses = pose_ups.size();

  // The gyro's rates (calibrated if known) and the cross-check, which also
  // gives the bias the sweep's windows use; the initial rest's mean rate
  // starts it when there is one.
  std::vector<Vector3d> w;
  Vector3d bias0 = Vector3d::Zero();
  if (!gyr.empty()) {
    for (const auto& g : gyr) w.push_back(g.allFinite() ? opt.gyr_cal.apply(g) : Vector3d::Zero());
    if (!statics.empty() && statics.front().begin == 0)
      bias0 = interval_mean(std::span<const Vector3d>(w), statics.front());
  }
  GyroCheck gc;
  if (!w.empty()) gc = gyro_check(w, rows, dirs, rate_hz, bias0, opt.lm);
  res.gyro_bias = gc.ok ? gc.bias : bias0;

  // Sweep windows: accelerometer and field carried into one frame by the
  // integrated rate, averaged over window_s, and brought back to the centre.
  std::vector<Vector3d> win_ups, win_fields;
  std::vector<double> win_t, win_norm;
  if (!w.empty()) {
    const std::size_t n = acc.size();
    const double dt = 1.0 / rate_hz;
    std::vector<Vector4d> q(n);
    q[0] = Vector4d(1, 0, 0, 0);
    for (std::size_t i = 0; i + 1 < n; ++i) {
      const Vector3d w0 = w[i] - res.gyro_bias, w1 = w[i + 1] - res.gyro_bias;
      const Vector3d th = 0.5 * (w0 + w1) * dt + (dt * dt / 12.0) * w0.cross(w1);
      q[i + 1] = math::quat_normalized<double>(
          math::quat_multiply<double>(q[i], math::quat_from_rotation_vector<double>(th)));
    }
    std::vector<Vector3d> sa(n + 1, Vector3d::Zero()), sm(n + 1, Vector3d::Zero());
    std::vector<double> sn(n + 1, 0.0), cm(n + 1, 0.0);
    std::size_t r = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Vector3d a = acc[i].allFinite() ? acc_cal.apply(Vector3d(acc[i])) : Vector3d::Zero();
      sa[i + 1] = sa[i] + math::rotate<double>(q[i], a);
      sm[i + 1] = sm[i];
      sn[i + 1] = sn[i];
      cm[i + 1] = cm[i];
      if (r < rows.size() && rows[r] == i) {
        const Vector3d m = k * (all[r] - b);
        sm[i + 1] += math::rotate<double>(q[i], m);
        sn[i + 1] += m.norm();
        cm[i + 1] += 1.0;
        ++r;
      }
    }
    const auto half = static_cast<std::size_t>(std::max(1.0, 0.5 * opt.window_s * rate_hz));
    const auto stride = static_cast<std::size_t>(std::max(1.0, 0.25 * rate_hz));
    std::vector<Vector3d> ups, fields;
    std::vector<double> ts, norms, fnorm;
    for (std::size_t c = half; c + half < n; c += stride) {
      const std::size_t a = c - half, e = c + half + 1;
      const double cnt = cm[e] - cm[a];
      if (cnt < 5) continue;
      const Vector3d ma = (sa[e] - sa[a]) / static_cast<double>(e - a);
      const Vector3d mf = (sm[e] - sm[a]) / cnt;
      ups.push_back(math::rotate_inverse<double>(q[c], ma));
      fields.push_back(math::rotate_inverse<double>(q[c], mf));
      ts.push_back(static_cast<double>(c) / rate_hz);
      norms.push_back((sn[e] - sn[a]) / cnt);
      fnorm.push_back(ma.norm());
    }
    // Slow enough: the window's mean specific force is gravity to 2 %.
    const double g = median_of(fnorm);
    for (std::size_t i = 0; i < ups.size(); ++i) {
      if (std::abs(fnorm[i] - g) > 0.02 * g) continue;
      win_ups.push_back(ups[i].normalized());
      win_fields.push_back(fields[i].normalized());
      win_t.push_back(ts[i]);
      win_norm.push_back(norms[i]);
    }
    res.windows = win_ups.size();
  }

  DipFit fit;
  const bool use_poses = pose_ups.size() >= 5;
  if (use_poses) {
    res.alignment_method = "static poses";
    fit = fit_dip(pose_ups, pose_fields, opt.lm);
  } else if (win_ups.size() >= 20) {
    res.alignment_method = "sweep";
    fit = fit_dip(win_ups, win_fields, opt.lm);
  } else {
    throw std::runtime_error(fmt::format(
        "magnetometer calibration: no gravity reference for the alignment to the accelerometer: "
        "{} static poses (need 5) and {} slow sweep windows (need 20){}",
        pose_ups.size(), win_ups.size(), gyr.empty() ? "; the recording has no gyroscope" : ""));
  }
  if (fit.rcond < 1e-10)
    res.warnings.push_back(
        "alignment ill-conditioned: the orientations are too similar; alignment kept");
  res.alignment = fit.r;
  res.alignment_angle_deg = rotation_angle_deg(fit.r);
  res.dip_deg = fit.dip_deg;
  res.dip_std_before_deg = fit.std_before_deg;
  res.dip_std_after_deg = fit.std_after_deg;
  if (gc.ok) {
    res.gyro_alignment_angle_deg = rotation_angle_deg(gc.r);
    res.gyro_vs_accel_deg = rotation_angle_deg(gc.r * fit.r.transpose());
    res.gyro_residual_deg = gc.residual_deg;
  }

  // m_cal = R K (m - b) = S^-1 (m - b): Eq. 6 with S^m = (R K)^-1.
  try {
    res.calibration = sensor::AxisCalibration((res.alignment * k).inverse(), b);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("magnetometer calibration failed: {}", e.what()));
  }
  std::vector<Vector3d> cal;
  for (const auto& m : all) cal.push_back(res.calibration.apply(Vector3d(m)));
  res.before = norm_spread(all);
  res.after = norm_spread(cal);

  // The field over time: per pose, or per sweep window. Without an
  // accelerometer calibration the raw axes' bias (up to 0.1 g) tilts gravity
  // by degrees depending on the orientation, so the dip splits nothing then.
  MagCalOptions seg_opt = opt;
  if (acc_cal.is_identity()) seg_opt.split_dip_deg = std::numeric_limits<double>::infinity();
  if (use_poses) {
    std::vector<double> norms;
    for (const auto& iv : statics) {
      const Vector3d mm = interval_mean(mag, iv);
      if (mm.allFinite()) norms.push_back(res.calibration.apply(mm).norm());
    }
    res.segments = field_segments(pose_t, norms, fit.dips, duration, seg_opt);
  } else {
    res.segments = field_segments(win_t, win_norm, fit.dips, duration, seg_opt);
  }
  if (res.after.std > 2.0 * res.noise_ut + 0.005 * res.after.mean)
    res.warnings.push_back(fmt::format(
        "the calibrated field norm still varies by {:.2f} uT (std), more than the sensor noise "
        "({:.2f} uT) explains: magnetic disturbances during the recording?",
        res.after.std, res.noise_ut));
  return res;
}

}  // namespace mimu::calib
