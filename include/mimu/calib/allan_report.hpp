// The Allan characterisation of one node from a static recording (paper
// Fig. 3): every gyro and accelerometer axis, its noise terms, and the
// Kalibr-style imu.yaml that estimators (Kalibr, VINS, OpenVINS) read.
#pragma once

#include <Eigen/Core>
#include <array>
#include <nlohmann/json.hpp>
#include <span>
#include <string>

#include "mimu/calib/allan.hpp"

namespace mimu::calib {

struct TriadAllan {
  std::array<AllanCurve, 3> curves;
  std::array<NoiseFit, 3> fits;
};

struct AllanReport {
  std::string name;  // e.g. the recording's file name
  double rate_hz = 0;
  std::size_t samples = 0;
  TriadAllan gyr, acc;  // rad/s, m/s^2
};

/// Throws std::invalid_argument for fewer than 100 samples or a non-finite
/// reading (the log must be a clean static one).
AllanReport allan_report(std::span<const Eigen::Vector3d> gyr, std::span<const Eigen::Vector3d> acc,
                         double rate_hz, const std::string& name, const AllanOptions& opt = {});

/// Kalibr's imu.yaml: noise densities (N, white noise) and random walks (K,
/// bias random walk), each the largest of the three axes (the estimator
/// takes one figure per sensor; the worst axis is the safe one).
std::string kalibr_imu_yaml(const AllanReport& r, const std::string& topic = "/imu0");

/// Everything, per axis, with units in the names.
nlohmann::json allan_json(const AllanReport& r);

}  // namespace mimu::calib
