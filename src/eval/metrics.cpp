#include "mimu/eval/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "mimu/math/euler.hpp"
#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::eval {

namespace {

double clamp_unit(double x) {
  return std::clamp(x, -1.0, 1.0);
}

/// Symmetric band holding `coverage` of |values| (nearest-rank percentile).
double band(std::vector<double>& v, double coverage) {
  if (v.empty()) return 0.0;
  const auto k =
      static_cast<std::size_t>(std::ceil(coverage * static_cast<double>(v.size())) - 1.0);
  const auto idx = std::min(k, v.size() - 1);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}
}  // namespace

ErrorAngles error_angles(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_ref) {
  const Eigen::Vector4d e = math::quat_multiply<double>(q_est, math::quat_conjugate<double>(q_ref));
  const double w = e[0], z = e[3];
  ErrorAngles a;
  a.total_deg = 2.0 * std::acos(clamp_unit(std::abs(w))) * math::kDegPerRad;
  a.heading_deg = 2.0 * std::atan(std::abs(z / w)) * math::kDegPerRad;
  a.inclination_deg = 2.0 * std::acos(clamp_unit(std::sqrt(w * w + z * z))) * math::kDegPerRad;
  return a;
}

BroadErrors broad_errors(const std::vector<Eigen::Vector4d>& q_est,
                         const std::vector<Eigen::Vector4d>& q_ref,
                         const std::vector<std::uint8_t>& movement) {
  if (q_est.size() != q_ref.size() || (!movement.empty() && movement.size() != q_ref.size()))
    throw std::invalid_argument("broad_errors: estimate, reference and movement differ in length");
  double st = 0, sh = 0, si = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < q_ref.size(); ++i) {
    if (!movement.empty() && movement[i] == 0) continue;
    if (!q_ref[i].allFinite() || !q_est[i].allFinite()) continue;
    const ErrorAngles a = error_angles(q_est[i], q_ref[i]);
    st += a.total_deg * a.total_deg;
    sh += a.heading_deg * a.heading_deg;
    si += a.inclination_deg * a.inclination_deg;
    ++n;
  }
  if (n == 0) throw std::invalid_argument("broad_errors: no sample with movement and a reference");
  const double dn = static_cast<double>(n);
  return {std::sqrt(st / dn), std::sqrt(sh / dn), std::sqrt(si / dn), n};
}

Table2 table2_bands(const std::vector<Eigen::Vector4d>& q_est,
                    const std::vector<Eigen::Vector4d>& q_ref,
                    const std::vector<Eigen::Vector3d>& gyr, double sampling_rate_hz,
                    const Table2Options& opt) {
  const std::size_t n = q_ref.size();
  if (q_est.size() != n || gyr.size() != n)
    throw std::invalid_argument("table2_bands: estimate, reference and gyro differ in length");
  // Centred moving average of the rate norm, so a split does not flicker.
  std::vector<double> rate(n);
  for (std::size_t i = 0; i < n; ++i) rate[i] = gyr[i].allFinite() ? gyr[i].norm() : 0.0;
  const auto half = static_cast<std::size_t>(std::max(0.0, opt.smoothing_s * sampling_rate_hz / 2));
  std::vector<double> prefix(n + 1, 0.0);
  for (std::size_t i = 0; i < n; ++i) prefix[i + 1] = prefix[i] + rate[i];
  std::vector<double> yaw[3], pitch[3], roll[3];
  for (std::size_t i = 0; i < n; ++i) {
    if (!q_ref[i].allFinite() || !q_est[i].allFinite()) continue;
    const std::size_t lo = i >= half ? i - half : 0, hi = std::min(n, i + half + 1);
    const double r_dps =
        (prefix[hi] - prefix[lo]) / static_cast<double>(hi - lo) * math::kDegPerRad;
    const int cls = r_dps < opt.rest_below_dps ? 0 : (r_dps > opt.fast_above_dps ? 2 : 1);
    const auto ee = math::euler_zxy_from_quat<double>(q_est[i]);
    const auto er = math::euler_zxy_from_quat<double>(q_ref[i]);
    yaw[cls].push_back(std::abs(math::wrap_angle(ee.yaw - er.yaw)) * math::kDegPerRad);
    pitch[cls].push_back(std::abs(math::wrap_angle(ee.pitch - er.pitch)) * math::kDegPerRad);
    roll[cls].push_back(std::abs(math::wrap_angle(ee.roll - er.roll)) * math::kDegPerRad);
  }
  Table2 t;
  Band* bands[3] = {&t.rest, &t.slow, &t.fast};
  for (int c = 0; c < 3; ++c) {
    bands[c]->samples = yaw[c].size();
    bands[c]->yaw_deg = band(yaw[c], opt.coverage);
    bands[c]->pitch_deg = band(pitch[c], opt.coverage);
    bands[c]->roll_deg = band(roll[c], opt.coverage);
  }
  return t;
}

}  // namespace mimu::eval
