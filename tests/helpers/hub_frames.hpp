// A deterministic frame stream for the recorder tests: every value is a
// function of (tick, node), so a reader can check each stored row exactly.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/frame.hpp"

namespace mimu::hub::testing {

inline std::vector<NodeInfo> test_nodes(std::size_t n) {
  std::vector<NodeInfo> out;
  for (std::size_t i = 0; i < n; ++i)
    out.push_back(
        {"node" + std::to_string(i), "ICM-20602+MMC3416", "SN" + std::to_string(100 + i)});
  return out;
}

inline Frame test_frame(std::uint64_t tick, std::size_t nodes, double rate_hz) {
  Frame f;
  f.tick = tick;
  f.rate_hz = rate_hz;
  f.time_ns = 5'000'000'000 +
              static_cast<std::int64_t>(std::llround(static_cast<double>(tick) * 1e9 / rate_hz));
  f.nodes.resize(nodes);
  for (std::size_t i = 0; i < nodes; ++i) {
    NodeFrame& n = f.nodes[i];
    const double t = static_cast<double>(tick) / rate_hz;
    const double k = static_cast<double>(i + 1);
    // Every 97th sample of node 1 is missing; the magnetometer runs at half rate.
    n.raw.status = (i == 1 && tick % 97 == 50) ? NodeStatus::kMissing : NodeStatus::kOk;
    n.raw.counter = static_cast<std::uint16_t>(tick * 3 + i);
    n.raw.device_time_ns =
        static_cast<std::int64_t>(tick) * 1'000'000 + static_cast<std::int64_t>(i);
    n.raw.receive_time_ns = f.time_ns + 20'000 + static_cast<std::int64_t>(tick % 13) * 1000;
    n.raw.has_mag = tick % 2 == 0;
    n.raw.gyr = math::Vec3<double>(std::sin(t * k), std::cos(t), 0.001 * static_cast<double>(tick));
    n.raw.acc = math::Vec3<double>(0.1 * k, -0.2, 9.81 + 0.01 * std::sin(t));
    n.raw.mag = math::Vec3<double>(20.0 + k, -5.0, 40.0 + std::cos(t));
    n.gyr = n.raw.gyr * 1.01;
    n.acc = n.raw.acc * 0.99;
    n.mag = n.raw.mag + math::Vec3<double>(1, 2, 3);
    const double a = 0.5 * t * k;
    n.quat = math::Quat<double>(std::cos(a), std::sin(a), 0.0, 0.0);
    n.filter_flags = static_cast<std::uint32_t>(tick % 5);
    n.fresh = n.raw.status == NodeStatus::kOk;
  }
  return f;
}

}  // namespace mimu::hub::testing
