// Sensor error models of one node (paper, Eq. 1-3): raw = S * true + b +
// stochastic error, then range saturation and quantisation. Units are SI as
// everywhere (rad/s, m/s^2, uT).
//
// Stochastic error per axis, each term visible in the Allan deviation:
//   white noise of density N (ADEV N / sqrt(tau)),
//   bias instability B (flat ADEV floor 0.664 B; approximated by a bank of
//     first-order Gauss-Markov processes, two per decade of correlation time,
//     scaled so that the floor is 0.664 B),
//   bias random walk K (ADEV K sqrt(tau / 3)).
// Deterministic error per node: S (scale, misalignment, non-orthogonality;
// for the magnetometer also soft iron) and b (turn-on bias; hard iron), drawn
// from the datasheet tolerances unless fixed explicitly.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "mimu/sim/random.hpp"

namespace mimu::sim {

struct TriadModel {
  double noise_density = 0.0;         // unit/sqrt(Hz): sigma per sample = N sqrt(rate)
  double bias_instability = 0.0;      // unit
  double random_walk = 0.0;           // unit/sqrt(s)
  double flicker_tau_min_s = 0.05;    // span of the Gauss-Markov bank approximating
  double flicker_tau_max_s = 5000.0;  // flicker (1/f) bias noise
  double range = std::numeric_limits<double>::infinity();  // saturation at +-range
  double lsb = 0.0;                                        // quantisation step; 0: none
  // Per-node deterministic errors, drawn once per node:
  double scale_sigma = 0.0;          // relative, per axis
  double cross_axis_sigma = 0.0;     // relative, off-diagonal of S
  double bias_sigma = 0.0;           // unit, per axis
  std::optional<Eigen::Matrix3d> S;  // fixed instead of drawn
  std::optional<Eigen::Vector3d> b;
};

struct SensorModel {
  std::string name;  // e.g. "MPU-9150"
  TriadModel gyr, acc, mag;
};

/// Datasheet-based presets: "mpu9150" (MPU-9150 with its AK8975 magnetometer,
/// the paper's baseline node) and "icm20602" (ICM-20602 with MMC3416, the
/// improved node). nullopt for another name.
std::optional<SensorModel> sensor_preset(const std::string& name);
std::vector<std::string> sensor_preset_names();

/// The same model with S = I and b = 0 (already calibrated output).
SensorModel without_deterministic_errors(SensorModel m);

/// S and b of one triad drawn from its tolerances (or the fixed values).
struct TriadErrors {
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
};
TriadErrors draw_errors(const TriadModel& m, Rng& rng);

/// The stochastic part of one triad sampled at a fixed rate: white noise plus
/// the bias-instability bank plus the random walk, per axis.
class TriadNoise {
 public:
  TriadNoise(const TriadModel& m, double rate_hz, std::uint64_t seed, std::uint64_t stream);
  /// The next sample's error (advances the bias states by one step).
  Eigen::Vector3d next();
  /// The slowly varying part only (bias instability + random walk) at the
  /// current step, for the truth datasets.
  const Eigen::Vector3d& drift() const { return drift_; }

 private:
  Rng rng_;
  double white_sigma_ = 0.0, rw_sigma_ = 0.0;
  std::vector<double> phi_, drive_;  // per Gauss-Markov process
  std::vector<Eigen::Vector3d> gm_;  // states
  Eigen::Vector3d rw_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d drift_ = Eigen::Vector3d::Zero();
};

/// Saturation then quantisation, as the ADC does.
Eigen::Vector3d digitise(const Eigen::Vector3d& v, const TriadModel& m);

/// Allan deviation of a unit-variance Gauss-Markov process of correlation
/// time T at cluster time tau (analytic); used to scale the bank.
double gauss_markov_adev(double tau, double corr_time);

}  // namespace mimu::sim
