// The orientation stream a hub publishes to an MQTT broker ("past
// one machine"), and what `mimu collect` decodes. One message is a batch of
// consecutive frames of one hub; every frame keeps the hub's tick counter and
// time, every node its own sample counter and device time, so that a
// collector can merge many hubs by time and count what was lost. Layout
// (docs/mqtt.md), little-endian:
//
//   offset size field
//    0     4    magic "MIMQ"
//    4     1    version (1)
//    5     1    node count N (1..255)
//    6     2    frame count F (1..1000)
//    8     4    batch sequence number (per hub, from 0; wraps)
//   12     4    node rate, Hz, IEEE-754 binary32
//   16     ...  F frames: tick u64, time_ns i64, then N nodes of 32 bytes:
//               counter u16, status u8, reserved u8, filter flags u32,
//               device time ns i64, quaternion w x y z binary32 (sensor to ENU)
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace mimu::hub {
struct Frame;
}

namespace mimu::net {

inline constexpr std::uint8_t kStreamVersion = 1;
inline constexpr std::size_t kStreamHeaderSize = 16;
inline constexpr std::size_t kStreamNodeSize = 32;
inline constexpr std::size_t kStreamFrameHeaderSize = 16;
inline constexpr std::size_t kStreamMaxFrames = 1000;

struct StreamNode {
  std::uint16_t counter = 0;
  std::uint8_t status = 0;  // hub::NodeStatus: 0 ok, 1 missing, 2 late, 3 corrupt
  std::uint32_t flags = 0;  // fusion::SampleFlag bits
  std::int64_t device_time_ns = 0;
  std::array<float, 4> quat{1.0f, 0.0f, 0.0f, 0.0f};
  friend bool operator==(const StreamNode&, const StreamNode&) = default;
};

struct StreamFrame {
  std::uint64_t tick = 0;
  std::int64_t time_ns = 0;  // the hub's time of the tick (the master's time once synchronised)
  std::vector<StreamNode> nodes;
  friend bool operator==(const StreamFrame&, const StreamFrame&) = default;
};

struct StreamBatch {
  std::uint32_t seq = 0;
  float rate_hz = 0.0f;
  std::vector<StreamFrame> frames;  // all with the same node count
  friend bool operator==(const StreamBatch&, const StreamBatch&) = default;
};

/// A message that is not a well-formed batch; the text names the field.
class PayloadError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

std::vector<std::uint8_t> encode_batch(const StreamBatch& batch);
StreamBatch decode_batch(std::span<const std::uint8_t> bytes);

/// The stream's view of one hub frame (orientation and counters only).
StreamFrame to_stream_frame(const hub::Frame& frame);

}  // namespace mimu::net
