// The simulator proper: samples a scenario's nodes at the node rate, with the
// motion integrated at a high internal rate, the sensor errors of Eq. 1-3 and
// the environment's field, and keeps the ground truth beside the readings.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mimu/sensor/calibration.hpp"
#include "mimu/sim/environment.hpp"
#include "mimu/sim/motion.hpp"
#include "mimu/sim/sensor_model.hpp"

namespace mimu::sim {

/// A complete simulated session: who moves how, in which world, with which
/// sensors.
struct Scenario {
  std::string name;
  double duration_s = 60.0;
  std::vector<NodeMount> nodes;
  Environment env;
  SensorModel sensor;
  double movement_from_s = 0.0;  // `movement` is 1 from here on (after the initial rest)
  bool record_mounts = false;    // NodeOutput::truth_mount set (body-tracking sessions)
};

struct SimOptions {
  double rate_hz = 1000.0;            // node (gyro/accel) rate
  double mag_rate_hz = 500.0;         // magnetometer rate; >= rate_hz: every row
  double internal_rate_hz = 10000.0;  // motion integration rate (at least this)
  std::uint64_t seed = 1;
};

/// One node's output: raw readings (S, b, noise, saturation, quantisation
/// applied: what the node would send), the true orientation, and the truth
/// beside them. sim::write_simulated_hdf5 (node_recording.hpp) writes it.
struct NodeOutput {
  std::string name;
  std::string scenario, sensor_model, info;
  double rate_hz = 0, mag_rate_hz = 0;
  std::uint64_t seed = 0;
  std::vector<std::int64_t> time_ns;
  std::vector<Eigen::Vector3d> gyr, acc;        // raw, rad/s and m/s^2
  std::vector<Eigen::Vector3d> mag;             // raw, uT; NaN rows between magnetometer samples
  std::vector<Eigen::Vector4d> quat;            // true orientation [w, x, y, z], sensor to ENU
  std::vector<std::uint8_t> movement;           // 1 after the initial rest
  std::vector<Eigen::Vector3d> truth_gyr;       // rad/s, sensor frame
  std::vector<Eigen::Vector3d> truth_acc;       // m/s^2, specific force R^T (a + g up)
  std::vector<Eigen::Vector3d> truth_mag;       // uT, field in the sensor frame (every row)
  std::vector<Eigen::Vector3d> truth_pos;       // m, ENU, sensor position
  std::vector<Eigen::Vector3d> truth_gyr_bias;  // rad/s: b + bias drift, as in Eq. 1
  sensor::NodeCalibration calibration;          // the S and b used (Eq. 1-3)
  /// The node's mount [w, x, y, z] (body -> sensor frame: q_sensor = q_body
  /// (x) mount) when the scenario records it (Scenario::record_mounts).
  std::optional<Eigen::Vector4d> truth_mount;
  /// Largest angle between the integrated orientation and the motion's
  /// analytic one (rad): how well the truth rate integrates to the truth.
  double max_integration_error_rad = 0.0;
};

using Progress = std::function<void(double fraction)>;

/// Simulates node `index` of the scenario. Deterministic in (scenario,
/// options, index): each node and sensor draws from its own seeded stream.
NodeOutput simulate_node(const Scenario& sc, std::size_t index, const SimOptions& opt,
                         const Progress& progress = {});

}  // namespace mimu::sim
