// Allan deviation of inertial sensor noise (IEEE Std 952 style), and the
// noise terms read off it: the tool behind the paper's Figure 3 and the
// sensor characterisation of the calibration toolkit.
#pragma once

#include <cstddef>
#include <span>
#include <vector>

namespace mimu::calib {

struct AllanOptions {
  int points_per_decade = 10;  // log-spaced cluster sizes
  /// Largest cluster time as a fraction of the record (the overlapping
  /// estimator needs 2 m < N; above ~1/10 the estimate gets very noisy).
  double max_tau_fraction = 0.1;
};

/// One overlapping Allan deviation curve.
struct AllanCurve {
  std::vector<double> tau_s;
  std::vector<double> adev;               // same unit as the samples
  std::vector<std::size_t> cluster_size;  // m, samples per cluster
  std::vector<std::size_t> terms;         // N - 2m + 1 terms in each sum
};

/// Overlapping Allan deviation of samples y (a rate or specific force,
/// evenly spaced at rate_hz) at log-spaced cluster times from 1 / rate_hz.
/// Throws std::invalid_argument for fewer than 3 samples, a non-positive rate
/// or a non-finite sample.
AllanCurve allan_deviation(std::span<const double> y, double rate_hz, const AllanOptions& opt = {});

/// The three classic noise terms and where the curve has its minimum.
struct NoiseFit {
  double noise_density = 0;     // N: unit/sqrt(Hz), the slope -1/2 line at tau = 1 s
  double bias_instability = 0;  // B: unit, flat floor / 0.664
  double random_walk = 0;       // K: unit/sqrt(s), the slope +1/2 line at tau = 3 s
  double min_adev = 0;          // smallest ADEV of the curve
  double min_tau_s = 0;         // where it is
};

/// Fits sigma^2(tau) = N^2 / tau + (0.664 B)^2 + K^2 tau / 3, the sum of the
/// three lines of slope -1/2, 0 and +1/2 on the log-log plot, by least
/// squares on the relative error, each point weighted by its number of
/// independent clusters (so the noisy long-tau end counts less). Terms that
/// would come out negative are dropped (set to 0) and the rest refitted.
NoiseFit fit_noise(const AllanCurve& curve);

}  // namespace mimu::calib
