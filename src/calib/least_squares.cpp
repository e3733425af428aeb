#include "mimu/calib/least_squares.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace mimu::calib {
namespace {

Eigen::MatrixXd jacobian(const ResidualFunction& f, const Eigen::VectorXd& x, int m) {
  const auto n = x.size();
  Eigen::MatrixXd j(m, n);
  Eigen::VectorXd xp = x, rp(m), rm(m);
  for (Eigen::Index k = 0; k < n; ++k) {
    // Step ~ cbrt(eps) scaled by the parameter: the central difference's
    // truncation and rounding errors balance there.
    const double h = 6e-6 * std::max(1.0, std::abs(x[k]));
    xp[k] = x[k] + h;
    f(xp, rp);
    xp[k] = x[k] - h;
    f(xp, rm);
    xp[k] = x[k];
    j.col(k) = (rp - rm) / (2 * h);
  }
  return j;
}

}  // namespace

LmResult levenberg_marquardt(const ResidualFunction& f, const Eigen::VectorXd& x0, int m,
                             const LmOptions& opt) {
  const auto n = x0.size();
  if (m < n) throw std::invalid_argument("levenberg_marquardt: fewer residuals than parameters");
  LmResult res;
  res.x = x0;
  res.residuals.resize(m);
  f(res.x, res.residuals);
  if (!res.residuals.allFinite())
    throw std::invalid_argument("levenberg_marquardt: non-finite residual at the start");
  res.cost = 0.5 * res.residuals.squaredNorm();
  double lambda = opt.initial_lambda;
  Eigen::VectorXd r_new(m);
  for (int it = 0; it < opt.max_iterations; ++it) {
    res.iterations = it + 1;
    const Eigen::MatrixXd j = jacobian(f, res.x, m);
    const Eigen::MatrixXd jtj = j.transpose() * j;
    const Eigen::VectorXd g = j.transpose() * res.residuals;
    if (g.lpNorm<Eigen::Infinity>() < 1e-300) {
      res.converged = true;
      break;
    }
    bool accepted = false;
    // Raise the damping until the step lowers the cost (or give up).
    for (int tries = 0; tries < 30 && !accepted; ++tries) {
      Eigen::MatrixXd a = jtj;
      for (Eigen::Index k = 0; k < n; ++k) a(k, k) += lambda * std::max(jtj(k, k), 1e-12);
      const Eigen::VectorXd step = a.ldlt().solve(-g);
      if (!step.allFinite()) {
        lambda *= 10;
        continue;
      }
      const Eigen::VectorXd x_new = res.x + step;
      f(x_new, r_new);
      const double cost_new = r_new.allFinite() ? 0.5 * r_new.squaredNorm() : INFINITY;
      if (cost_new < res.cost) {
        const double decrease = (res.cost - cost_new) / std::max(res.cost, 1e-300);
        const double step_rel = step.norm() / std::max(1e-12, res.x.norm());
        res.x = x_new;
        res.residuals = r_new;
        res.cost = cost_new;
        lambda = std::max(lambda / 10, 1e-12);
        accepted = true;
        if (decrease < opt.cost_tolerance || step_rel < opt.step_tolerance) res.converged = true;
      } else {
        lambda *= 10;
      }
    }
    if (opt.progress) opt.progress(it + 1, res.cost);
    if (!accepted) {
      // No damping lowers the cost: at a minimum to rounding.
      res.converged = true;
      break;
    }
    if (res.converged) break;
  }
  const Eigen::MatrixXd j = jacobian(f, res.x, m);
  const Eigen::MatrixXd jtj = j.transpose() * j;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(jtj);
  const auto& sv = svd.singularValues();
  res.rcond = sv[0] > 0 ? sv[sv.size() - 1] / sv[0] : 0.0;
  if (m > n && res.rcond > 1e-15) {
    const double s2 = 2 * res.cost / static_cast<double>(m - n);
    res.covariance = jtj.inverse() * s2;
  }
  return res;
}

}  // namespace mimu::calib
