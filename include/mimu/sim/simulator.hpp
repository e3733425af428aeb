// The simulator proper: samples a scenario's nodes at the node rate, with the
// motion integrated at a high internal rate, the sensor errors of Eq. 1-3 and
// the environment's field, and keeps the ground truth beside the readings.
#pragma once

#include <array>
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

/// One node simulated sample by sample from start_s on: simulate_node's
/// loop for a live source whose motion is decided while it plays (the hub's
/// simulated subject, told to stand and to walk on). The node reads through
/// the sensor errors (S, b) simulate_node draws for it; its noise starts
/// afresh at start_s, and the motion is at rest before start_s. `sc` must
/// outlive the stream.
class NodeStream {
 public:
  struct Sample {
    double t = 0;           // s, motion time
    Vec3 gyr, acc, mag;     // raw; mag NaN between magnetometer samples
    Quat quat;              // true orientation [w, x, y, z], sensor to ENU
    bool movement = false;  // t >= the scenario's movement_from_s
    Vec3 truth_gyr, truth_acc, truth_mag, truth_pos, truth_gyr_bias;
    double integration_error_rad = 0;  // integrated against analytic orientation
  };
  NodeStream(const Scenario& sc, std::size_t index, const SimOptions& opt, double start_s = 0.0);
  /// The next sample; the first is at start_s, then one per 1 / rate_hz.
  const Sample& next();
  const sensor::NodeCalibration& calibration() const { return cal_; }

 private:
  struct SensorState {
    Quat q;
    Vec3 w;
  };
  SensorState state_at(std::int64_t j) const;
  Vec3 position(double t);
  Vec3 acceleration(double t);

  const Scenario& sc_;
  const NodeMount& node_;
  double rate_hz_, mag_rate_hz_, start_s_, dt_, h_;
  int substeps_ = 1;
  TriadErrors eg_, ea_, em_;
  TriadNoise ng_, na_, nm_;
  sensor::NodeCalibration cal_;
  // Rotation states on the internal grid t_j = start_s + j h around the
  // current substep j: win = {s(j-1), s(j), s(j+1), s(j+2)}, whose rates
  // the integrator takes; at a sample, s(j) is the sample's own state.
  std::array<SensorState, 4> win_;
  std::int64_t grid_ = 0;
  Quat q_;
  std::size_t k_ = 0;
  std::int64_t mag_count_ = -1;
  // The sensor's recent positions by time (to the nanosecond): at 1 kHz
  // the acceleration's difference asks at every sample for four positions
  // its neighbours asked for already, and a position (the whole chain's
  // pose) is the simulator's costliest evaluation.
  struct Memo {
    bool used = false;
    std::int64_t t_ns = 0;
    Vec3 p = Vec3::Zero();
  };
  std::array<Memo, 8> memo_{};
  std::size_t memo_next_ = 0;
  Sample s_;
};

/// The samples a node of the scenario gives at opt.rate_hz over its duration
/// (those simulate_node returns and a NodeStream gives in order).
std::size_t sample_count(const Scenario& sc, const SimOptions& opt);

/// Simulates node `index` of the scenario. Deterministic in (scenario,
/// options, index): each node and sensor draws from its own seeded stream.
NodeOutput simulate_node(const Scenario& sc, std::size_t index, const SimOptions& opt,
                         const Progress& progress = {});

}  // namespace mimu::sim
