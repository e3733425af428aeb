// Where the hub's node samples come from: one interface for the
// simulated daisy chain, the replay of a recording and real hardware. A
// source is polled once per sync tick by the acquisition thread; it never
// blocks longer than the tick allows and never throws for a node fault: a
// missing, late or corrupt node sample is reported in its status instead.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mimu/math/quaternion.hpp"

namespace mimu::hub {

/// Why a node's slot in a tick holds no usable sample.
enum class NodeStatus : std::uint8_t {
  kOk = 0,       // a fresh sample for this tick
  kMissing = 1,  // nothing arrived for this tick (node silent or dropped out)
  kLate = 2,     // arrived after the tick's deadline (kept, flagged)
  kCorrupt = 3,  // arrived but failed its CRC / range checks; values not used
};

/// One node's raw sample for one tick, in sensor units after the node's
/// own scaling to SI (rad/s, m/s^2, uT) but before the calibration of Eq. 4-6.
struct RawNodeSample {
  NodeStatus status = NodeStatus::kMissing;
  std::uint16_t counter = 0;         // the node's own sample counter (wraps)
  std::int64_t device_time_ns = 0;   // the node clock's timestamp of the sample
  std::int64_t receive_time_ns = 0;  // hub monotonic clock when it was read
  math::Vec3<double> gyr = math::Vec3<double>::Zero();
  math::Vec3<double> acc = math::Vec3<double>::Zero();
  math::Vec3<double> mag = math::Vec3<double>::Zero();
  bool has_mag = false;  // the magnetometer runs at its own, lower rate
};

/// Static description of one node as the source knows it.
struct NodeInfo {
  std::string name;    // e.g. "pelvis", "node3"
  std::string model;   // e.g. "ICM-20602+MMC3416", "MPU-9150", "replay"
  std::string serial;  // stable id used to find the node's calibration
};

/// A chain of nodes sampled on a common sync tick.
class NodeSource {
 public:
  virtual ~NodeSource() = default;
  virtual std::vector<NodeInfo> nodes() const = 0;
  /// Sample rates the source supports (the hub's presets are 100, 200, 500, 1000).
  virtual bool supports_rate(double hz) const = 0;
  /// Switches the node rate; takes effect from the next tick.
  virtual void set_rate(double hz) = 0;
  virtual double rate() const = 0;
  /// Reads tick `tick` into `out` (resized to nodes().size()). Returns false
  /// when the source has ended (a replay at its end); node faults are not an end.
  virtual bool read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) = 0;
};

}  // namespace mimu::hub
