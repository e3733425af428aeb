#include "mimu/calib/magnetometer_calibration.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "mimu/math/quaternion.hpp"

namespace mimu::calib {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Matrix3d symmetric_from(const Eigen::VectorXd& x, Eigen::Index at) {
  Eigen::Matrix3d k;
  k << x[at], x[at + 1], x[at + 2], x[at + 1], x[at + 3], x[at + 4], x[at + 2], x[at + 4],
      x[at + 5];
  return k;
}

double stddev(const std::vector<double>& v) {
  double m = 0;
  for (double e : v) m += e;
  m /= static_cast<double>(v.size());
  double s = 0;
  for (double e : v) s += (e - m) * (e - m);
  return v.size() > 1 ? std::sqrt(s / static_cast<double>(v.size() - 1)) : 0.0;
}

}  // namespace

NormSpread norm_spread(const std::vector<Eigen::Vector3d>& v) {
  NormSpread s;
  if (v.empty()) return s;
  std::vector<double> n;
  for (const auto& e : v) n.push_back(e.norm());
  s.min = *std::min_element(n.begin(), n.end());
  s.max = *std::max_element(n.begin(), n.end());
  for (double e : n) s.mean += e;
  s.mean /= static_cast<double>(n.size());
  s.std = stddev(n);
  return s;
}

MagCalResult calibrate_magnetometer(std::span<const Eigen::Vector3d> mag,
                                    std::span<const Eigen::Vector3d> acc,
                                    std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                    const sensor::AxisCalibration& acc_cal,
                                    const MagCalOptions& opt) {
  if (mag.size() != acc.size())
    throw std::invalid_argument(
        "magnetometer calibration: magnetometer and accelerometer lengths differ");
  std::vector<Eigen::Vector3d> all;
  for (const auto& m : mag)
    if (m.allFinite()) all.push_back(m);
  if (all.size() < 50)
    throw std::runtime_error(fmt::format(
        "magnetometer calibration: {} magnetometer samples, need at least 50", all.size()));
  // Fit samples: evenly thinned so the refinement's cost stays bounded.
  std::vector<Eigen::Vector3d> pts;
  const std::size_t stride =
      std::max<std::size_t>(1, all.size() / std::max<std::size_t>(opt.max_fit_samples, 10));
  for (std::size_t i = 0; i < all.size(); i += stride) pts.push_back(all[i]);

  // 1. Algebraic ellipsoid: m^T A m + 2 v^T m = 1 (linear least squares;
  // valid while the origin lies inside the ellipsoid, i.e. hard iron smaller
  // than the field, as it must be for a usable sensor).
  const auto np = static_cast<Eigen::Index>(pts.size());
  Eigen::MatrixXd d(np, 9);
  for (Eigen::Index i = 0; i < np; ++i) {
    const Eigen::Vector3d& p = pts[static_cast<std::size_t>(i)];
    d.row(i) << p.x() * p.x(), 2 * p.x() * p.y(), 2 * p.x() * p.z(), p.y() * p.y(),
        2 * p.y() * p.z(), p.z() * p.z(), 2 * p.x(), 2 * p.y(), 2 * p.z();
  }
  const Eigen::VectorXd sol = d.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(np));
  Eigen::Matrix3d a = symmetric_from(sol, 0);
  const Eigen::Vector3d v = sol.tail<3>();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(a);
  if (es.eigenvalues().minCoeff() <= 0)
    throw std::runtime_error(
        "magnetometer calibration: the readings do not lie on an ellipsoid (turn the node through "
        "more orientations, away from magnetic disturbances)");
  const Eigen::Vector3d centre = -a.ldlt().solve(v);
  const double scale = 1.0 + centre.dot(a * centre);
  a /= scale;  // (m - c)^T A (m - c) = 1
  es.compute(a);
  // Semi-axes 1/sqrt(eig); keep their geometric mean unless a norm is given.
  const double volume_radius = std::pow(es.eigenvalues().prod(), -1.0 / 6.0);
  const double field = opt.field_ut > 0 ? opt.field_ut : volume_radius;
  const Eigen::Matrix3d k0 = field * es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() *
                             es.eigenvectors().transpose();

  // 2. Geometric refinement: |K (m - b)| = F per sample (the field norm, as
  // the accelerometer's gravity norm), K symmetric (6) and b (3).
  Eigen::VectorXd x0(9);
  x0 << centre, k0(0, 0), k0(0, 1), k0(0, 2), k0(1, 1), k0(1, 2), k0(2, 2);
  auto f = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
    const Eigen::Matrix3d k = symmetric_from(x, 3);
    for (Eigen::Index i = 0; i < np; ++i)
      r[i] = (k * (pts[static_cast<std::size_t>(i)] - x.head<3>())).norm() - field;
  };
  const LmResult lm = levenberg_marquardt(f, x0, static_cast<int>(np), opt.lm);
  MagCalResult res;
  res.iterations = lm.iterations;
  res.field_ut = field;
  const Eigen::Vector3d b = lm.x.head<3>();
  const Eigen::Matrix3d k = symmetric_from(lm.x, 3);
  res.soft_iron_inverse = k;
  res.samples = all.size();

  // 3. Alignment: per static pose, gravity (calibrated accelerometer) and
  // field (soft/hard iron removed); find R and the dip d with
  // up . (R m) = -sin d for all poses (field below the horizontal).
  const StaticDetection det = detect_static(acc, gyr, rate_hz, opt.detection);
  std::vector<Eigen::Vector3d> ups, fields;
  for (const auto& iv : det.intervals) {
    const Eigen::Vector3d mm = interval_mean(mag, iv);
    if (!mm.allFinite()) continue;
    ups.push_back(acc_cal.apply(interval_mean(acc, iv)).normalized());
    fields.push_back((k * (mm - b)).normalized());
  }
  res.poses = ups.size();
  if (ups.size() < 3)
    throw std::runtime_error(fmt::format(
        "magnetometer calibration: {} static poses with magnetometer samples, need at least 3 for "
        "the alignment to the accelerometer",
        ups.size()));
  const auto npose = static_cast<int>(ups.size());
  double sin_dip0 = 0;
  for (int i = 0; i < npose; ++i)
    sin_dip0 -= ups[static_cast<std::size_t>(i)].dot(fields[static_cast<std::size_t>(i)]);
  sin_dip0 /= npose;
  auto g = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
    const Eigen::Vector4d q = math::quat_from_rotation_vector<double>(Eigen::Vector3d(x.head<3>()));
    for (int i = 0; i < npose; ++i) {
      const auto u = static_cast<std::size_t>(i);
      r[i] = ups[u].dot(math::rotate<double>(q, fields[u])) + std::sin(x[3]);
    }
  };
  Eigen::VectorXd y0(4);
  y0 << 0, 0, 0, std::asin(std::clamp(sin_dip0, -1.0, 1.0));
  std::vector<double> dips_before, dips_after;
  for (int i = 0; i < npose; ++i) {
    const auto u = static_cast<std::size_t>(i);
    dips_before.push_back(-std::asin(std::clamp(ups[u].dot(fields[u]), -1.0, 1.0)) / kDeg);
  }
  if (npose >= 5) {
    const LmResult al = levenberg_marquardt(g, y0, npose, opt.lm);
    const Eigen::Vector4d q =
        math::quat_from_rotation_vector<double>(Eigen::Vector3d(al.x.head<3>()));
    res.alignment = math::rotation_matrix<double>(q);
    res.alignment_angle_deg = al.x.head<3>().norm() / kDeg;
    if (al.rcond < 1e-10)
      res.warnings.push_back("alignment ill-conditioned: static poses too similar; alignment kept");
  } else {
    res.warnings.push_back(fmt::format(
        "only {} static poses: magnetometer-to-accelerometer alignment skipped (need 5)", npose));
  }
  for (int i = 0; i < npose; ++i) {
    const auto u = static_cast<std::size_t>(i);
    dips_after.push_back(-std::asin(std::clamp(ups[u].dot(res.alignment * fields[u]), -1.0, 1.0)) /
                         kDeg);
  }
  double dip = 0;
  for (double e : dips_after) dip += e;
  res.dip_deg = dip / npose;
  res.dip_std_before_deg = stddev(dips_before);
  res.dip_std_after_deg = stddev(dips_after);

  // m_cal = R K (m - b) = S^-1 (m - b): Eq. 6 with S^m = (R K)^-1.
  try {
    res.calibration = sensor::AxisCalibration((res.alignment * k).inverse(), b);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("magnetometer calibration failed: {}", e.what()));
  }
  std::vector<Eigen::Vector3d> cal;
  for (const auto& m : all) cal.push_back(res.calibration.apply(Eigen::Vector3d(m)));
  res.before = norm_spread(all);
  res.after = norm_spread(cal);
  // The sensor's own noise, from the scatter within the static poses: a norm
  // spread well above it means the field itself changed (disturbances).
  double var = 0;
  std::size_t nvar = 0;
  for (const auto& iv : det.intervals) {
    const Eigen::Vector3d mean = res.calibration.apply(Eigen::Vector3d(interval_mean(mag, iv)));
    if (!mean.allFinite()) continue;
    for (std::size_t i = iv.begin; i < iv.end; ++i) {
      if (!mag[i].allFinite()) continue;
      var += (res.calibration.apply(Eigen::Vector3d(mag[i])) - mean).squaredNorm() / 3.0;
      ++nvar;
    }
  }
  res.noise_ut = nvar > 0 ? std::sqrt(var / static_cast<double>(nvar)) : 0.0;
  if (res.after.std > 2.0 * res.noise_ut + 0.005 * res.after.mean)
    res.warnings.push_back(fmt::format(
        "the calibrated field norm still varies by {:.2f} uT (std), more than the sensor noise "
        "({:.2f} uT) explains: magnetic disturbances during the recording?",
        res.after.std, res.noise_ut));
  return res;
}

}  // namespace mimu::calib
