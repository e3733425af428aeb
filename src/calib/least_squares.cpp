#include "mimu/calib/least_squares.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unsupported/Eigen/LevenbergMarquardt>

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

/// The problem in the shape Eigen's Levenberg-Marquardt (MINPACK's lmder,
/// unsupported/Eigen/LevenbergMarquardt, part of libeigen3-dev) asks for.
struct Problem : Eigen::DenseFunctor<double> {
  Problem(const ResidualFunction& f, int n, int m, const LmOptions& opt)
      : Eigen::DenseFunctor<double>(n, m), f_(f), m_(m), opt_(opt) {}
  int operator()(const Eigen::VectorXd& x, Eigen::VectorXd& r) const {
    f_(x, r);
    if (opt_.progress) opt_.progress(++calls_, 0.5 * r.squaredNorm());
    return r.allFinite() ? 0 : -1;  // a negative value stops the solver
  }
  int df(const Eigen::VectorXd& x, Eigen::MatrixXd& j) const {
    j = jacobian(f_, x, m_);
    ++jacobians_;  // one per iteration of the solver
    return 0;
  }
  int jacobians() const { return jacobians_; }

 private:
  const ResidualFunction& f_;
  int m_;
  const LmOptions& opt_;
  mutable int calls_ = 0;
  mutable int jacobians_ = 0;
};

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
  Problem problem(f, static_cast<int>(n), m, opt);
  Eigen::LevenbergMarquardt<Problem> lm(problem);
  lm.setMaxfev(opt.max_iterations * static_cast<int>(n + 1));
  lm.setFtol(opt.cost_tolerance);
  lm.setXtol(opt.step_tolerance);
  const Eigen::LevenbergMarquardtSpace::Status status = lm.minimize(res.x);
  res.iterations = problem.jacobians();
  res.converged = status == Eigen::LevenbergMarquardtSpace::RelativeReductionTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::RelativeErrorTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::RelativeErrorAndReductionTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::CosinusTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::FtolTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::XtolTooSmall ||
                  status == Eigen::LevenbergMarquardtSpace::GtolTooSmall;
  f(res.x, res.residuals);
  res.cost = 0.5 * res.residuals.squaredNorm();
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
