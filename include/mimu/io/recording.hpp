// One node's recording in memory: the BROAD layout (paper-independent, the
// benchmark's own), plus per-sample timestamps.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace mimu::io {

/// Raised for every problem with an input or output file. what() names the
/// file and, where it applies, the dataset, column, line or field.
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Recording {
  std::string source;                 // the file it was read from
  std::string info;                   // free text (BROAD's `info` attribute)
  double sampling_rate_hz = 0.0;      // nominal rate
  std::vector<std::int64_t> time_ns;  // per sample, from the file or from the rate
  std::vector<Eigen::Vector3d> gyr;   // rad/s
  std::vector<Eigen::Vector3d> acc;   // m/s^2
  std::vector<Eigen::Vector3d> mag;   // uT; NaN rows: no magnetometer sample at this step
  /// Optical reference [w, x, y, z], sensor relative to ENU; NaN rows where
  /// occluded. Empty when the recording has no reference.
  std::vector<Eigen::Vector4d> ref_quat;
  /// Samples that count for error figures; empty when the file has none.
  std::vector<std::uint8_t> movement;

  std::size_t size() const { return gyr.size(); }
  bool has_reference() const { return !ref_quat.empty(); }
};

/// Per-sample output of a filter run.
struct Estimates {
  std::string filter;
  std::string frame = "enu";
  std::vector<std::int64_t> time_ns;
  std::vector<Eigen::Vector4d> quat;       // [w, x, y, z]
  std::vector<Eigen::Vector3d> euler_zxy;  // yaw, pitch, roll in degrees
  std::vector<std::uint32_t> flags;        // fusion::SampleFlag bits
  std::size_t size() const { return quat.size(); }
};

}  // namespace mimu::io
