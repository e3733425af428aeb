#include "mimu/calib/static_detector.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace mimu::calib {

Eigen::Vector3d interval_mean(std::span<const Eigen::Vector3d> v, const Interval& iv) {
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (std::size_t i = iv.begin; i < iv.end && i < v.size(); ++i) {
    if (!v[i].allFinite()) continue;
    s += v[i];
    ++n;
  }
  if (n == 0) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  return s / static_cast<double>(n);
}

StaticDetection detect_static(std::span<const Eigen::Vector3d> acc,
                              std::span<const Eigen::Vector3d> gyr, double rate_hz,
                              const StaticOptions& opt) {
  if (!(rate_hz > 0)) throw std::invalid_argument("detect_static: rate must be > 0");
  if (!gyr.empty() && gyr.size() != acc.size())
    throw std::invalid_argument("detect_static: gyroscope and accelerometer lengths differ");
  const std::size_t n = acc.size();
  const auto half =
      static_cast<std::size_t>(std::max(1.0, std::round(0.5 * opt.window_s * rate_hz)));
  const auto init = static_cast<std::size_t>(std::round(opt.initial_rest_s * rate_hz));
  if (init < 2 * half + 1 || n < init + 2 * half + 1)
    throw std::invalid_argument(fmt::format(
        "detect_static: {} samples at {:g} Hz; need an initial rest of {:g} s longer than the "
        "{:g} s window, and more after it",
        n, rate_hz, opt.initial_rest_s, opt.window_s));

  // Prefix sums of x and x^2 per axis give every window's variance in O(1).
  std::vector<Eigen::Vector3d> s1(n + 1, Eigen::Vector3d::Zero()),
      s2(n + 1, Eigen::Vector3d::Zero()), g1(n + 1, Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < n; ++i) {
    if (!acc[i].allFinite())
      throw std::invalid_argument(
          fmt::format("detect_static: accelerometer row {} is not finite", i));
    s1[i + 1] = s1[i] + acc[i];
    s2[i + 1] = s2[i] + acc[i].cwiseProduct(acc[i]);
    g1[i + 1] = g1[i] + (gyr.empty() || !gyr[i].allFinite() ? Eigen::Vector3d::Zero() : gyr[i]);
  }
  auto stat = [&](std::size_t a, std::size_t b) {
    const double m = static_cast<double>(b - a);
    const Eigen::Vector3d mean = (s1[b] - s1[a]) / m;
    const Eigen::Vector3d var = ((s2[b] - s2[a]) / m - mean.cwiseProduct(mean)).cwiseMax(0.0);
    return std::sqrt(var.sum());
  };
  // The claimed rest must be still: a window inside it whose statistic
  // exceeds threshold_factor x the rest's median window (or whose mean rate
  // leaves the rest's median rate by max_rate) is motion, and a threshold or
  // gyro bias taken from it would be wrong. Refuse, saying where it moves.
  {
    std::vector<double> stats;
    std::vector<Eigen::Vector3d> rates;
    for (std::size_t a = 0; a + 2 * half + 1 <= init; ++a) {
      stats.push_back(stat(a, a + 2 * half + 1));
      rates.push_back((g1[a + 2 * half + 1] - g1[a]) / static_cast<double>(2 * half + 1));
    }
    std::vector<double> sorted = stats;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double med = std::max(sorted[sorted.size() / 2], 1e-6);
    Eigen::Vector3d med_rate = Eigen::Vector3d::Zero();
    for (int c = 0; c < 3; ++c) {
      std::vector<double> v;
      for (const auto& r : rates) v.push_back(r[c]);
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      med_rate[c] = v[v.size() / 2];
    }
    for (std::size_t a = 0; a < stats.size(); ++a) {
      const bool moving = stats[a] > opt.threshold_factor * med ||
                          (!gyr.empty() && opt.max_rate_rad_s > 0 &&
                           (rates[a] - med_rate).norm() > opt.max_rate_rad_s);
      if (!moving) continue;
      const double t = static_cast<double>(a + 2 * half) / rate_hz;
      throw std::runtime_error(fmt::format(
          "the initial rest of {:g} s is not still: the node moves at {:.2f} s (accelerometer "
          "statistic {:.2g} against {:.2g} m/s^2 over the rest{}); give the length of the real "
          "rest (at most {:.1f} s here) or record a still start",
          opt.initial_rest_s, t, stats[a], med,
          !gyr.empty() && (rates[a] - med_rate).norm() > opt.max_rate_rad_s
              ? fmt::format(", rate {:.2f} deg/s off the rest's",
                            (rates[a] - med_rate).norm() * 57.29577951308232)
              : "",
          std::floor(10.0 * t) / 10.0));
    }
  }
  StaticDetection d;
  d.init_statistic = stat(0, init);
  // Quantisation can make a quiet accelerometer's variance almost zero; keep
  // the threshold above one LSB-sized wobble so rests are still found.
  d.threshold = opt.threshold_factor * std::max(d.init_statistic, 1e-6);
  const Eigen::Vector3d rest_rate = (g1[init] - g1[0]) / static_cast<double>(init);

  std::vector<char> still(n, 0);
  for (std::size_t i = half; i + half < n; ++i) {
    const std::size_t a = i - half, b = i + half + 1;
    bool ok = stat(a, b) < d.threshold;
    if (ok && !gyr.empty() && opt.max_rate_rad_s > 0) {
      const Eigen::Vector3d mean_rate = (g1[b] - g1[a]) / static_cast<double>(b - a);
      ok = (mean_rate - rest_rate).norm() < opt.max_rate_rad_s;
    }
    still[i] = ok ? 1 : 0;
  }
  // The initial rest is static by definition (its threshold comes from it).
  for (std::size_t i = 0; i < init; ++i) still[i] = 1;
  const auto min_len = static_cast<std::size_t>(std::round(opt.min_static_s * rate_hz));
  for (std::size_t i = 0; i < n;) {
    if (!still[i]) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < n && still[j]) ++j;
    if (j - i >= std::max<std::size_t>(min_len, 1)) d.intervals.push_back({i, j});
    i = j;
  }
  return d;
}

}  // namespace mimu::calib
