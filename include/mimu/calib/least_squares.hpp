// Dense nonlinear least squares for the calibration fits of section 4.2:
// Eigen's Levenberg-Marquardt (MINPACK's lmder, unsupported/Eigen) with a
// central-difference Jacobian, plus the covariance and conditioning the fits
// report. The problems are small (at most 12 parameters); docs/calibration.md
// says why this rather than Ceres.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>

namespace mimu::calib {

/// r = f(x); r has a fixed length for a problem.
using ResidualFunction = std::function<void(const Eigen::VectorXd& x, Eigen::VectorXd& r)>;

struct LmOptions {
  int max_iterations = 200;
  double cost_tolerance = 1e-14;  // stop when the relative cost decrease falls below
  double step_tolerance = 1e-12;  // or the step's norm relative to x does
  /// Called after every evaluation of the residuals (count, cost); for
  /// progress on long fits.
  std::function<void(int, double)> progress;
};

struct LmResult {
  Eigen::VectorXd x;
  Eigen::VectorXd residuals;
  double cost = 0;  // 1/2 sum r^2
  int iterations = 0;
  bool converged = false;
  /// Parameter covariance (J^T J)^-1 s^2 with s^2 = sum r^2 / (m - n): the
  /// residual scatter taken as the measurement noise. Empty when m <= n or
  /// J^T J is singular.
  Eigen::MatrixXd covariance;
  /// Reciprocal condition number of J^T J at the solution (0: singular):
  /// how well the data determine the parameters.
  double rcond = 0;
};

/// Minimises 1/2 |f(x)|^2 from x0 with m residuals. Marquardt's scaling
/// (damping lambda diag(J^T J)) keeps the step sensible when parameters have
/// different units (a bias in m/s^2 beside a dimensionless scale). Central
/// differences for the Jacobian. Throws std::invalid_argument for m < n or a
/// non-finite residual at x0.
LmResult levenberg_marquardt(const ResidualFunction& f, const Eigen::VectorXd& x0, int m,
                             const LmOptions& opt = {});

}  // namespace mimu::calib
