// One sync tick of the hub's pipeline: every node's raw sample, its
// calibrated values (Eq. 4-6) and the filter's orientation and flags. This is
// what the recorder, the server's subscriptions and the plugins receive.
#pragma once

#include <cstdint>
#include <vector>

#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::hub {

/// One node in one frame. When raw.status != kOk the calibrated values and
/// the orientation are the node's last known ones (held), and `fresh` is false.
struct NodeFrame {
  RawNodeSample raw;
  math::Vec3<double> gyr = math::Vec3<double>::Zero();      // calibrated, rad/s
  math::Vec3<double> acc = math::Vec3<double>::Zero();      // calibrated, m/s^2
  math::Vec3<double> mag = math::Vec3<double>::Zero();      // calibrated, uT
  math::Quat<double> quat = math::identity_quat<double>();  // [w,x,y,z], sensor to ENU
  std::uint32_t filter_flags = 0;                           // fusion::SampleFlag bits of this step
  bool fresh = false;  // this tick's sample went through the filter
};

/// One sync tick across the chain.
struct Frame {
  std::uint64_t tick = 0;    // counts from 0 at start; never skips
  std::int64_t time_ns = 0;  // hub monotonic time of the tick
  double rate_hz = 0.0;      // node rate in effect for this tick
  std::vector<NodeFrame> nodes;
};

}  // namespace mimu::hub
