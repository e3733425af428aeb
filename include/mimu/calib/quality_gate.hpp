// The quality gate every calibration passes before it is written: is the
// result physically plausible for the sensor's class (biases, scale factors
// and misalignments within the datasheet tolerances, the magnetometer's
// alignment within a few degrees), is the fit redundant (its sigma can be
// estimated at all), does it hold on parts of the recording it did not see
// (held-out residuals near the noise floor), and is the input in SI units at
// all. A failing gate names every failed check and says what to record.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "mimu/calib/inertial_calibration.hpp"
#include "mimu/calib/magnetometer_calibration.hpp"

namespace mimu::calib {

/// Datasheet limits of a sensor class (worst-case tolerances, not 3 sigma).
struct SensorClass {
  std::string name = "consumer MEMS";
  // MPU-6050/9150, ICM-20602, LSM6/9DS1, BMI160: zero-g offset up to
  // +-150 mg, sensitivity +-3 %, cross-axis +-2 %; plus mounting on the board.
  double acc_bias_m_s2 = 0.2 * 9.80665;
  double acc_scale = 0.05, acc_cross = 0.05;
  // Zero-rate offset up to +-20 dps (MPU-6050), +-30 with temperature.
  double gyr_bias_rad_s = 30.0 * 0.017453292519943295;
  double gyr_scale = 0.05, gyr_cross = 0.05;
  // Hard iron below twice the field (the ellipsoid fit needs the origin
  // inside); soft iron: S^m's singular values within [0.5, 2] of the field
  // norm chosen and within a ratio of 1.5 of each other (board steel, not
  // a magnet on the sensor).
  double mag_bias_fields = 2.0;
  double mag_gain_lo = 0.5, mag_gain_hi = 2.0, mag_anisotropy = 1.5;
  double max_alignment_deg = 5.0;  // magnetometer to accelerometer axes
};

struct GateResult {
  std::vector<std::string> passed, failed;  // one line per check
  std::string advice;                       // what to record instead (empty when passed)
  bool ok() const { return failed.empty(); }
};

GateResult gate_accelerometer(const AccelCalResult& r, const SensorClass& c = {});
GateResult gate_gyroscope(const GyroCalResult& r, const SensorClass& c = {});
GateResult gate_magnetometer(const MagCalResult& r, const SensorClass& c = {});

/// Empty when the readings look like SI units (m/s^2, rad/s, uT); otherwise
/// why they look like raw counts (or another unit), naming the sensor.
std::string check_units_accel(std::span<const Eigen::Vector3d> acc, double gravity);
std::string check_units_gyro(std::span<const Eigen::Vector3d> gyr);
std::string check_units_mag(std::span<const Eigen::Vector3d> mag);

}  // namespace mimu::calib
