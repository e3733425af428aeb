#include "mimu/calib/allan.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace mimu::calib {

AllanCurve allan_deviation(std::span<const double> y, double rate_hz, const AllanOptions& opt) {
  const std::size_t n = y.size();
  if (n < 3) throw std::invalid_argument("allan_deviation: need at least 3 samples");
  if (!(rate_hz > 0) || !std::isfinite(rate_hz))
    throw std::invalid_argument("allan_deviation: rate must be finite and > 0");
  if (opt.points_per_decade < 1)
    throw std::invalid_argument("allan_deviation: points_per_decade < 1");
  // Phase x_k = sum of (y - mean) / rate; removing the mean keeps x small, so
  // its second differences keep their digits over long records (a constant
  // offset does not change the Allan variance).
  double mean = 0;
  for (double v : y) {
    if (!std::isfinite(v)) throw std::invalid_argument("allan_deviation: non-finite sample");
    mean += v;
  }
  mean /= static_cast<double>(n);
  const double dt = 1.0 / rate_hz;
  std::vector<double> x(n + 1, 0.0);
  for (std::size_t i = 0; i < n; ++i) x[i + 1] = x[i] + (y[i] - mean) * dt;

  const auto max_m = std::max<std::size_t>(
      1, std::min((n - 1) / 2,
                  static_cast<std::size_t>(opt.max_tau_fraction * static_cast<double>(n))));
  AllanCurve c;
  std::size_t last = 0;
  for (int k = 0;; ++k) {
    const auto m = static_cast<std::size_t>(
        std::llround(std::pow(10.0, static_cast<double>(k) / opt.points_per_decade)));
    if (m > max_m) break;
    if (m == last) continue;
    last = m;
    // sigma^2(tau) = 1 / (2 tau^2 (N - 2m + 1)) sum_k (x_{k+2m} - 2 x_{k+m} + x_k)^2
    const std::size_t terms = n + 1 - 2 * m;
    double sum = 0;
    for (std::size_t i = 0; i < terms; ++i) {
      const double d = x[i + 2 * m] - 2.0 * x[i + m] + x[i];
      sum += d * d;
    }
    const double tau = static_cast<double>(m) * dt;
    c.tau_s.push_back(tau);
    c.adev.push_back(std::sqrt(sum / (2.0 * tau * tau * static_cast<double>(terms))));
    c.cluster_size.push_back(m);
    c.terms.push_back(terms);
  }
  return c;
}

NoiseFit fit_noise(const AllanCurve& c) {
  NoiseFit f;
  const std::size_t n = c.tau_s.size();
  if (n == 0) return f;
  const auto mn = std::min_element(c.adev.begin(), c.adev.end());
  f.min_adev = *mn;
  f.min_tau_s = c.tau_s[static_cast<std::size_t>(mn - c.adev.begin())];

  // Basis of sigma^2(tau) over the unknowns (N^2, Bf^2, K^2), Bf = 0.664 B.
  auto basis = [&](std::size_t i, int j) {
    const double t = c.tau_s[i];
    return j == 0 ? 1.0 / t : (j == 1 ? 1.0 : t / 3.0);
  };
  // Relative residuals (model / measured - 1), weighted by sqrt of the
  // number of independent clusters (~ terms / m): the estimate's relative
  // variance falls as 1 / clusters.
  double best_cost = std::numeric_limits<double>::infinity();
  Eigen::Vector3d best = Eigen::Vector3d::Zero();
  for (int mask = 1; mask < 8; ++mask) {
    std::vector<int> cols;
    for (int j = 0; j < 3; ++j)
      if (mask & (1 << j)) cols.push_back(j);
    Eigen::MatrixXd a(n, static_cast<Eigen::Index>(cols.size()));
    Eigen::VectorXd b(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double avar = c.adev[i] * c.adev[i];
      const double w = std::sqrt(
          std::max(1.0, static_cast<double>(c.terms[i]) / static_cast<double>(c.cluster_size[i])));
      const double s = avar > 0 ? w / avar : 0.0;
      for (std::size_t j = 0; j < cols.size(); ++j)
        a(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = basis(i, cols[j]) * s;
      b[static_cast<Eigen::Index>(i)] = avar * s;
    }
    const Eigen::VectorXd x = a.colPivHouseholderQr().solve(b);
    if ((x.array() < 0).any()) continue;
    const double cost = (a * x - b).squaredNorm();
    if (cost < best_cost) {
      best_cost = cost;
      best.setZero();
      for (std::size_t j = 0; j < cols.size(); ++j) best[cols[j]] = x[static_cast<Eigen::Index>(j)];
    }
  }
  f.noise_density = std::sqrt(best[0]);
  f.bias_instability = std::sqrt(best[1]) / 0.664;
  f.random_walk = std::sqrt(best[2]);
  return f;
}

}  // namespace mimu::calib
