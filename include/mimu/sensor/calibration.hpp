// Deterministic sensor errors and their removal (paper, Eq. 1-6).
//
// A raw reading obeys raw = S * true + b + noise (Eq. 1-3), where S holds
// scale, misalignment and non-orthogonality (and, for the magnetometer, soft
// iron) and b the bias (and hard iron). Calibration finds S and b; at run time
// the calibrated reading is S^-1 (raw - b) (Eq. 4-6).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <cstdint>
#include <string>

namespace mimu::sensor {

/// S and b of one three-axis sensor, with S^-1 cached so that apply() costs
/// one 3x3 product.
class AxisCalibration {
 public:
  AxisCalibration() = default;
  /// Throws std::invalid_argument when S is not finite or not invertible.
  AxisCalibration(const Eigen::Matrix3d& scale_misalignment, const Eigen::Vector3d& bias);

  const Eigen::Matrix3d& scale_misalignment() const { return s_; }
  const Eigen::Vector3d& bias() const { return b_; }
  bool is_identity() const;

  /// Eq. 4-6: S^-1 (raw - b).
  template <typename T>
  Eigen::Matrix<T, 3, 1> apply(const Eigen::Matrix<T, 3, 1>& raw) const {
    return (s_inv_ * (raw.template cast<double>() - b_)).template cast<T>();
  }

 private:
  Eigen::Matrix3d s_ = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d s_inv_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b_ = Eigen::Vector3d::Zero();
};

/// Everything a node stores about itself (paper section 2.1: the calibration
/// lives on the node's EEPROM).
struct NodeCalibration {
  std::uint32_t node_id = 0;
  std::string sensor_model;  // e.g. "MPU-9150", "ICM-20602+MMC3416"
  std::string date;          // ISO 8601, when the calibration was made
  double temperature_c = 0;  // NaN-free: has_temperature says if it is known
  bool has_temperature = false;
  AxisCalibration gyr;  // rad/s
  AxisCalibration acc;  // m/s^2
  AxisCalibration mag;  // uT
};

/// Reads a calibration JSON file (see docs/calibration.md). Throws
/// std::runtime_error naming the file and the field on any problem.
NodeCalibration read_calibration_json(const std::string& path);
void write_calibration_json(const std::string& path, const NodeCalibration& cal);

}  // namespace mimu::sensor
