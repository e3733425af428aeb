#include "mimu/calib/inertial_calibration.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <stdexcept>

#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::calib {
namespace {
const char* const kAxis[3] = {"x", "y", "z"};

// x = [b (3), K00, K10, K11, K20, K21, K22]: K = S^-1 lower triangular.
Eigen::Matrix3d lower_from(const Eigen::VectorXd& x) {
  Eigen::Matrix3d k = Eigen::Matrix3d::Zero();
  k(0, 0) = x[3];
  k(1, 0) = x[4];
  k(1, 1) = x[5];
  k(2, 0) = x[6];
  k(2, 1) = x[7];
  k(2, 2) = x[8];
  return k;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double e : v) s += e * e;
  return v.empty() ? 0.0 : std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

void lower_triangular_factor(const Eigen::Matrix3d& s, Eigen::Matrix3d& l, Eigen::Matrix3d& q) {
  // s^T = Qr R (QR) gives s = R^T Qr^T: L = R^T, Q = Qr^T; then make L's
  // diagonal positive (D L D-compatible sign flips, D^2 = I).
  const Eigen::HouseholderQR<Eigen::Matrix3d> qr(s.transpose());
  const Eigen::Matrix3d r = qr.matrixQR().triangularView<Eigen::Upper>();
  const Eigen::Matrix3d qr_q = qr.householderQ();
  l = r.transpose();
  q = qr_q.transpose();
  for (int i = 0; i < 3; ++i) {
    if (l(i, i) < 0) {
      l.col(i) *= -1;
      q.row(i) *= -1;
    }
  }
}

AccelCalResult fit_accelerometer(const std::vector<Eigen::Vector3d>& means,
                                 const AccelCalOptions& opt) {
  if (static_cast<int>(means.size()) < opt.min_poses)
    throw std::runtime_error(fmt::format(
        "accelerometer calibration: {} static poses found, need at least {} (hold the node still "
        "in more orientations, or lower the detection threshold)",
        means.size(), opt.min_poses));
  const double g = opt.gravity;
  const int m = static_cast<int>(means.size());
  // Residual per pose: |K (a - b)| - g (the gravity norm, Eq. 5 at rest).
  auto f = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
    const Eigen::Matrix3d k = lower_from(x);
    const Eigen::Vector3d b = x.head<3>();
    for (int i = 0; i < m; ++i) r[i] = (k * (means[static_cast<std::size_t>(i)] - b)).norm() - g;
  };
  Eigen::VectorXd x0(9);
  x0 << 0, 0, 0, 1, 0, 1, 0, 0, 1;
  const LmResult lm = levenberg_marquardt(f, x0, m, opt.lm);

  AccelCalResult res;
  res.pose_means = means;
  const Eigen::Matrix3d k = lower_from(lm.x);
  try {
    res.calibration = sensor::AxisCalibration(k.inverse(), lm.x.head<3>());
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("accelerometer calibration failed: {}", e.what()));
  }
  for (const auto& a : means) {
    res.residual_before.push_back(a.norm() - g);
    res.residual_after.push_back(res.calibration.apply(Eigen::Vector3d(a)).norm() - g);
  }
  res.rms_before = rms(res.residual_before);
  res.rms_after = rms(res.residual_after);
  res.rcond = lm.rcond;
  res.iterations = lm.iterations;
  if (lm.covariance.size() > 0) {
    for (int i = 0; i < 3; ++i) res.bias_sigma[i] = std::sqrt(lm.covariance(i, i));
    // S_ii = 1 / K_ii, so the relative sigma of S_ii is that of K_ii.
    const int diag[3] = {3, 5, 8};
    for (int i = 0; i < 3; ++i)
      res.scale_sigma[i] = std::sqrt(lm.covariance(diag[i], diag[i])) / std::abs(lm.x[diag[i]]);
  }

  // Excitation: an axis's bias and scale separate only when poses point it
  // both up and down (and near each, a full +-g); say which axis lacks it.
  for (int j = 0; j < 3; ++j) {
    double hi = -1, lo = 1;
    for (const auto& a : means) {
      const double d = a[j] / std::max(a.norm(), 1e-9);
      hi = std::max(hi, d);
      lo = std::min(lo, d);
    }
    if (hi < 0.7 || lo > -0.7)
      res.warnings.push_back(fmt::format(
          "poses do not excite the {} axis: its gravity share ranges {:+.2f} to {:+.2f} of g "
          "(want beyond +-0.7 both ways); its bias and scale are poorly determined",
          kAxis[j], lo, hi));
  }
  if (lm.rcond < 1e-10)
    res.warnings.push_back(fmt::format(
        "the fit is ill-conditioned (reciprocal condition {:.1e}): the poses do not determine all "
        "9 parameters; add poses in other orientations",
        lm.rcond));
  if (!lm.converged) res.warnings.push_back("the fit did not converge in the iteration limit");

  // Leave-one-out: each pose against a fit of the others (started from the
  // full fit, so a few iterations each).
  if (m >= 10) {
    LmOptions lo = opt.lm;
    lo.progress = nullptr;
    for (int h = 0; h < m; ++h) {
      auto fh = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
        const Eigen::Matrix3d kk = lower_from(x);
        const Eigen::Vector3d bb = x.head<3>();
        for (int i = 0, j = 0; i < m; ++i)
          if (i != h) r[j++] = (kk * (means[static_cast<std::size_t>(i)] - bb)).norm() - g;
      };
      const LmResult l1 = levenberg_marquardt(fh, lm.x, m - 1, lo);
      res.residual_heldout.push_back(
          (lower_from(l1.x) * (means[static_cast<std::size_t>(h)] - l1.x.head<3>())).norm() - g);
    }
    res.rms_heldout = rms(res.residual_heldout);
  }
  return res;
}

double interval_noise(std::span<const Eigen::Vector3d> v, const Interval& iv) {
  const Eigen::Vector3d mean = interval_mean(v, iv);
  double s = 0;
  std::size_t n = 0;
  for (std::size_t i = iv.begin; i < iv.end && i < v.size(); ++i) {
    if (!v[i].allFinite()) continue;
    s += (v[i] - mean).squaredNorm();
    ++n;
  }
  return n > 1 ? std::sqrt(s / (3.0 * static_cast<double>(n - 1))) : 0.0;
}

AccelCalResult calibrate_accelerometer(std::span<const Eigen::Vector3d> acc,
                                       std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                       const AccelCalOptions& opt) {
  const StaticDetection det = detect_static(acc, gyr, rate_hz, opt.detection);
  std::vector<Eigen::Vector3d> means;
  for (const auto& iv : det.intervals) means.push_back(interval_mean(acc, iv));
  AccelCalResult r = fit_accelerometer(means, opt);
  r.poses = det.intervals;
  // The noise floor of a pose mean: the rest's per-sample noise over the
  // square root of the pose's length (the norm residual is one component).
  const double sigma = interval_noise(acc, det.intervals.front());
  double s2 = 0;
  for (const auto& iv : det.intervals) s2 += sigma * sigma / static_cast<double>(iv.size());
  r.noise_floor = std::sqrt(s2 / static_cast<double>(det.intervals.size()));
  return r;
}

Eigen::Vector3d static_gyro_bias(std::span<const Eigen::Vector3d> gyr, const Interval& rest,
                                 Eigen::Vector3d* sigma) {
  if (rest.end > gyr.size() || rest.size() < 2)
    throw std::invalid_argument("static_gyro_bias: the rest interval is outside the recording");
  const Eigen::Vector3d mean = interval_mean(gyr, rest);
  if (sigma) {
    Eigen::Vector3d var = Eigen::Vector3d::Zero();
    for (std::size_t i = rest.begin; i < rest.end; ++i) var += (gyr[i] - mean).cwiseAbs2();
    const auto n = static_cast<double>(rest.size());
    *sigma = (var / (n - 1)).cwiseSqrt() / std::sqrt(n);
  }
  return mean;
}

Eigen::Vector4d integrate_rotation(std::span<const Eigen::Vector3d> gyr, std::size_t a,
                                   std::size_t b, double dt, const Eigen::Matrix3d& k,
                                   const Eigen::Vector3d& bias) {
  Eigen::Vector4d q(1, 0, 0, 0);
  Eigen::Vector3d w0 = k * (gyr[a] - bias);
  for (std::size_t i = a; i < b; ++i) {
    const Eigen::Vector3d w1 = k * (gyr[i + 1] - bias);
    // Trapezoid plus the coning correction (w0 x w1) dt^2 / 12: third order
    // for a rate varying linearly across the step.
    const Eigen::Vector3d theta = 0.5 * (w0 + w1) * dt + (dt * dt / 12.0) * w0.cross(w1);
    q = math::quat_multiply<double>(q, math::quat_from_rotation_vector<double>(theta));
    w0 = w1;
  }
  return math::quat_normalized<double>(q);
}

GyroCalResult calibrate_gyroscope_poses(std::span<const Eigen::Vector3d> gyr,
                                        std::span<const Eigen::Vector3d> acc, double rate_hz,
                                        const sensor::AxisCalibration& acc_cal,
                                        const std::vector<Interval>& statics,
                                        const LmOptions& lm_opt) {
  if (gyr.size() != acc.size())
    throw std::invalid_argument(
        "gyroscope calibration: gyroscope and accelerometer lengths differ");
  if (statics.size() < 4)
    throw std::runtime_error(fmt::format(
        "gyroscope calibration: {} static poses found, need at least 4 (9 unknowns, 2 per motion)",
        statics.size()));
  GyroCalResult res;
  Eigen::Vector3d bias_sigma;
  const Eigen::Vector3d bias = static_gyro_bias(gyr, statics.front(), &bias_sigma);
  res.bias_sigma = bias_sigma;
  // Gravity direction per pose, in the calibrated accelerometer frame.
  std::vector<Eigen::Vector3d> up;
  for (const auto& iv : statics) up.push_back(acc_cal.apply(interval_mean(acc, iv)).normalized());
  const double dt = 1.0 / rate_hz;
  const std::size_t motions = statics.size() - 1;
  // Integrate from the last sample of one pose to the first of the next.
  auto residuals = [&](const Eigen::Matrix3d& k, Eigen::VectorXd& r) {
    for (std::size_t i = 0; i < motions; ++i) {
      const Eigen::Vector4d dq =
          integrate_rotation(gyr, statics[i].end - 1, statics[i + 1].begin, dt, k, bias);
      // dq takes the frame at pose i to the frame at pose i+1; a fixed
      // earth-frame vector is seen rotated back: u_{i+1} = R(dq)^T u_i.
      const Eigen::Vector3d pred = math::rotate_inverse<double>(dq, up[i]);
      r.segment<3>(static_cast<Eigen::Index>(3 * i)) = up[i + 1] - pred;
    }
  };
  auto f = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
    const Eigen::Matrix3d k =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(x.data());
    residuals(k, r);
  };
  const int m = static_cast<int>(3 * motions);
  Eigen::VectorXd x0(9);
  x0 << 1, 0, 0, 0, 1, 0, 0, 0, 1;
  Eigen::VectorXd r0(m);
  f(x0, r0);
  const LmResult lm = levenberg_marquardt(f, x0, m, lm_opt);
  const Eigen::Matrix3d k =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(lm.x.data());
  try {
    res.calibration = sensor::AxisCalibration(k.inverse(), bias);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("gyroscope calibration failed: {}", e.what()));
  }
  for (std::size_t i = 0; i < motions; ++i) {
    // |u - pred| is 2 sin(angle / 2) for unit vectors.
    auto angle = [](const Eigen::VectorXd& r, std::size_t j) {
      return 2 *
             std::asin(std::min(1.0, 0.5 * r.segment<3>(static_cast<Eigen::Index>(3 * j)).norm())) /
             math::kRadPerDeg;
    };
    res.residual_before.push_back(angle(r0, i));
    res.residual_after.push_back(angle(lm.residuals, i));
  }
  res.rms_before = rms(res.residual_before);
  res.rms_after = rms(res.residual_after);
  res.rcond = lm.rcond;
  res.iterations = lm.iterations;
  if (lm.rcond < 1e-8)
    res.warnings.push_back(fmt::format(
        "the fit is ill-conditioned (reciprocal condition {:.1e}): the motions between poses do "
        "not turn about every axis",
        lm.rcond));
  if (!lm.converged) res.warnings.push_back("the fit did not converge in the iteration limit");

  // Held out: fit on the even motions, evaluate the odd ones, and the other
  // way round (each motion's residual depends on K alone).
  if (motions >= 8) {
    LmOptions lo = lm_opt;
    lo.progress = nullptr;
    std::vector<double> held;
    for (std::size_t part = 0; part < 2; ++part) {
      std::vector<std::size_t> fit_on, test_on;
      for (std::size_t i = 0; i < motions; ++i) (i % 2 == part ? fit_on : test_on).push_back(i);
      auto one = [&](const Eigen::Matrix3d& kk, std::size_t i) {
        const Eigen::Vector4d dq =
            integrate_rotation(gyr, statics[i].end - 1, statics[i + 1].begin, dt, kk, bias);
        return Eigen::Vector3d(up[i + 1] - math::rotate_inverse<double>(dq, up[i]));
      };
      auto fh = [&](const Eigen::VectorXd& x, Eigen::VectorXd& r) {
        const Eigen::Matrix3d kk =
            Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(x.data());
        for (std::size_t j = 0; j < fit_on.size(); ++j)
          r.segment<3>(static_cast<Eigen::Index>(3 * j)) = one(kk, fit_on[j]);
      };
      const LmResult l1 = levenberg_marquardt(fh, lm.x, static_cast<int>(3 * fit_on.size()), lo);
      const Eigen::Matrix3d kk =
          Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(l1.x.data());
      for (std::size_t i : test_on)
        held.push_back(2 * std::asin(std::min(1.0, 0.5 * one(kk, i).norm())) / math::kRadPerDeg);
    }
    res.rms_heldout = rms(held);
  }
  // The floor: white rate noise integrated over each motion (angle random
  // walk, sigma dt sqrt(n)) and the noise of the two gravity directions.
  {
    const double sg = interval_noise(gyr, statics.front());
    const double sa = interval_noise(acc, statics.front());
    double s2 = 0;
    for (std::size_t i = 0; i < motions; ++i) {
      const double n = static_cast<double>(statics[i + 1].begin - statics[i].end + 1);
      const double g = std::max(1.0, acc_cal.apply(interval_mean(acc, statics[i])).norm());
      const double su = sa / g *
                        std::sqrt(1.0 / static_cast<double>(statics[i].size()) +
                                  1.0 / static_cast<double>(statics[i + 1].size()));
      // Two components perpendicular to gravity.
      s2 += 2.0 * (sg * sg * dt * dt * n + su * su);
    }
    res.noise_floor = std::sqrt(s2 / static_cast<double>(motions)) / math::kRadPerDeg;
  }
  return res;
}

GyroCalResult calibrate_gyroscope_turntable(std::span<const Eigen::Vector3d> gyr, double rate_hz,
                                            const std::vector<TurntableStep>& steps) {
  if (steps.size() < 4)
    throw std::runtime_error(fmt::format(
        "turn-table calibration: {} steps, need at least 4 (12 unknowns)", steps.size()));
  const auto n = static_cast<Eigen::Index>(steps.size());
  Eigen::MatrixXd w(4, n), mraw(3, n);
  std::vector<Interval> spans;
  for (Eigen::Index i = 0; i < n; ++i) {
    const TurntableStep& s = steps[static_cast<std::size_t>(i)];
    const auto a = static_cast<std::size_t>(std::ceil(s.t_start_s * rate_hz));
    const auto b = static_cast<std::size_t>(std::floor(s.t_end_s * rate_hz));
    if (!(s.t_end_s > s.t_start_s) || s.t_start_s < 0 || b > gyr.size() || b <= a + 1)
      throw std::runtime_error(
          fmt::format("turn-table step {}: [{:g}, {:g}] s is not inside the {:g} s recording",
                      i + 1, s.t_start_s, s.t_end_s, static_cast<double>(gyr.size()) / rate_hz));
    spans.push_back({a, b});
    w.col(i) << s.rate, 1.0;
    mraw.col(i) = interval_mean(gyr, spans.back());
  }
  // [S b] [w; 1] = mean raw rate (Eq. 1 averaged over the plateau).
  const Eigen::Matrix4d wwt = w * w.transpose();
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(wwt);
  const double rc = svd.singularValues()[3] / svd.singularValues()[0];
  if (rc < 1e-10)
    throw std::runtime_error(
        "turn-table calibration: the steps' rates do not span three axes (and a zero rate)");
  const Eigen::Matrix<double, 3, 4> sb = mraw * w.transpose() * wwt.inverse();
  GyroCalResult res;
  res.calibration = sensor::AxisCalibration(sb.leftCols<3>(), sb.col(3));
  for (Eigen::Index i = 0; i < n; ++i) {
    res.residual_before.push_back((mraw.col(i) - w.col(i).head<3>()).norm() / math::kRadPerDeg);
    res.residual_after.push_back((mraw.col(i) - sb * w.col(i)).norm() / math::kRadPerDeg);
  }
  res.rms_before = rms(res.residual_before);
  res.rms_after = rms(res.residual_after);
  res.rcond = rc;
  // Held out: each step against the fit of the others; the floor from the
  // rate scatter within each plateau (norm of three axes' mean noise).
  double floor2 = 0;
  for (std::size_t i = 0; i < spans.size(); ++i) {
    const double sg = interval_noise(gyr, spans[i]);
    floor2 += 3.0 * sg * sg / static_cast<double>(spans[i].size());
  }
  res.noise_floor = std::sqrt(floor2 / static_cast<double>(spans.size())) / math::kRadPerDeg;
  if (n > 4) {
    std::vector<double> held;
    for (Eigen::Index h = 0; h < n; ++h) {
      Eigen::MatrixXd wh(4, n - 1), mh(3, n - 1);
      for (Eigen::Index i = 0, j = 0; i < n; ++i)
        if (i != h) {
          wh.col(j) = w.col(i);
          mh.col(j++) = mraw.col(i);
        }
      const Eigen::Matrix4d a = wh * wh.transpose();
      if (Eigen::JacobiSVD<Eigen::Matrix4d>(a).singularValues()[3] < 1e-10 * a.norm()) continue;
      const Eigen::Matrix<double, 3, 4> sbh = mh * wh.transpose() * a.inverse();
      held.push_back((mraw.col(h) - sbh * w.col(h)).norm() / math::kRadPerDeg);
    }
    res.rms_heldout = rms(held);
  }
  if (n > 4) {
    // Bias sigma from the residual scatter through (W W^T)^-1.
    double ss = 0;
    for (double e : res.residual_after) ss += (e * math::kRadPerDeg) * (e * math::kRadPerDeg);
    const double s2 = ss / (3.0 * static_cast<double>(n - 4));
    res.bias_sigma = Eigen::Vector3d::Constant(std::sqrt(s2 * wwt.inverse()(3, 3)));
  }
  return res;
}

std::vector<TurntableStep> read_turntable_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open turn-table file", path));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(fmt::format("{}: not valid JSON ({})", path, e.what()));
  }
  if (!j.is_object() || !j.contains("steps") || !j.at("steps").is_array())
    throw std::runtime_error(fmt::format("{}: field 'steps': expected an array", path));
  std::vector<TurntableStep> steps;
  for (std::size_t i = 0; i < j.at("steps").size(); ++i) {
    const auto& s = j.at("steps")[i];
    const std::string where = fmt::format("{}: field 'steps[{}]", path, i);
    auto num = [&](const char* key) {
      if (!s.is_object() || !s.contains(key) || !s.at(key).is_number())
        throw std::runtime_error(fmt::format("{}.{}': expected a number", where, key));
      return s.at(key).get<double>();
    };
    TurntableStep t;
    t.t_start_s = num("t_start_s");
    t.t_end_s = num("t_end_s");
    if (!s.contains("rate_dps") || !s.at("rate_dps").is_array() || s.at("rate_dps").size() != 3)
      throw std::runtime_error(fmt::format("{}.rate_dps': expected 3 numbers (deg/s)", where));
    for (int k = 0; k < 3; ++k) {
      const auto& v = s.at("rate_dps")[static_cast<std::size_t>(k)];
      if (!v.is_number())
        throw std::runtime_error(fmt::format("{}.rate_dps[{}]': expected a number", where, k));
      t.rate[k] = v.get<double>() * math::kRadPerDeg;
    }
    steps.push_back(t);
  }
  return steps;
}

}  // namespace mimu::calib
