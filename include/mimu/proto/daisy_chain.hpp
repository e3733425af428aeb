// The daisy-chain frame (paper section 2.3: nodes on a 4 Mbit/s SPI daisy
// chain, up to 7 per chain at 1 kHz): what one node sends per sample. The
// node packs it (firmware/), the hub decodes it; both use this header, which
// needs neither heap nor exceptions. Layout (docs/firmware.md), little-endian
// except the CRC:
//
//   offset size field
//    0     1    sync 0xA5
//    1     1    version (high nibble, 1) | payload type (low nibble)
//    2     1    node id (position in the chain)
//    3     1    payload length in bytes (16 for a quaternion)
//    4     2    sample counter (wraps at 65536)
//    6     2    flags (fusion::SampleFlag bits of the step)
//    8     4    timestamp, microseconds of the node clock (wraps after 71 min)
//   12    16    quaternion [w, x, y, z], IEEE-754 binary32
//   28     2    CRC-16/CCITT-FALSE of bytes 0..27, big-endian, so that the
//               CRC over all 30 bytes is 0
//
// 30 bytes per node per sample: 7 nodes at 1 kHz are 1.7 Mbit/s of the
// chain's 4 Mbit/s.
//
// Payload type 2 (raw sample; a node that leaves the fusion to the hub) has
// the same header and a 20-byte payload, 34 bytes per frame:
//
//   12     6    gyroscope x, y, z: int16 counts as the sensor gave them
//   18     6    accelerometer x, y, z: int16 counts
//   24     6    magnetometer x, y, z: int16 counts (meaningful when bit 0 below is set)
//   30     1    bit 0: magnetometer sample fresh this tick; bits 1-2: gyro
//               full-scale code (0..3: 250/500/1000/2000 dps); bits 3-4:
//               accelerometer full-scale code (0..3: 2/4/8/16 g); others 0
//   31     1    reserved, 0
//   32     2    CRC-16 of bytes 0..31, as above
//
// The full-scale codes travel in every frame so the hub scales counts right
// even across a range change. hub/chain_budget.hpp checks what fits the chain.
#pragma once

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>

namespace mimu::proto {

inline constexpr std::uint8_t kSync = 0xA5;
inline constexpr std::uint8_t kVersion = 1;
inline constexpr std::size_t kHeaderSize = 12;
inline constexpr std::size_t kCrcSize = 2;

enum class PayloadType : std::uint8_t { kQuaternion = 1, kRawSample = 2 };

inline constexpr std::size_t kQuaternionPayloadSize = 16;
inline constexpr std::size_t kQuaternionFrameSize = kHeaderSize + kQuaternionPayloadSize + kCrcSize;
inline constexpr std::size_t kRawPayloadSize = 20;
inline constexpr std::size_t kRawFrameSize = kHeaderSize + kRawPayloadSize + kCrcSize;
/// The largest frame of any payload type (a receive buffer's size).
inline constexpr std::size_t kMaxFrameSize = kRawFrameSize;

/// One node's output for one sample.
struct Frame {
  std::uint8_t node_id = 0;
  std::uint16_t counter = 0;
  std::uint16_t flags = 0;
  std::uint32_t timestamp_us = 0;
  std::array<float, 4> quat{1.0f, 0.0f, 0.0f, 0.0f};  // [w, x, y, z], sensor relative to ENU

  friend bool operator==(const Frame&, const Frame&) = default;
};

/// One node's raw sensor sample for one tick (payload type 2).
struct RawFrame {
  std::uint8_t node_id = 0;
  std::uint16_t counter = 0;
  std::uint16_t flags = 0;  // node status bits; 0 when all is well
  std::uint32_t timestamp_us = 0;
  std::array<std::int16_t, 3> gyr{}, acc{}, mag{};  // sensor counts
  bool mag_valid = false;
  std::uint8_t gyro_fs = 0;   // 0..3: +-250, 500, 1000, 2000 dps
  std::uint8_t accel_fs = 0;  // 0..3: +-2, 4, 8, 16 g

  friend bool operator==(const RawFrame&, const RawFrame&) = default;
};

namespace detail {

constexpr std::array<std::uint16_t, 256> make_crc16_table() {
  std::array<std::uint16_t, 256> t{};
  for (unsigned i = 0; i < 256; ++i) {
    auto c = static_cast<std::uint16_t>(i << 8);
    for (int b = 0; b < 8; ++b)
      c = static_cast<std::uint16_t>((c & 0x8000u) ? (c << 1) ^ 0x1021u : c << 1);
    t[i] = c;
  }
  return t;
}
// A 512-byte table: a byte costs a few instructions instead of eight shifts.
inline constexpr std::array<std::uint16_t, 256> kCrc16Table = make_crc16_table();

constexpr void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
constexpr void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
constexpr std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
constexpr std::uint32_t get_u32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
         (std::uint32_t{p[3]} << 24);
}

}  // namespace detail

/// CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no
/// reflection, no final xor).
constexpr std::uint16_t crc16_ccitt(std::span<const std::uint8_t> data,
                                    std::uint16_t crc = 0xFFFF) {
  for (const std::uint8_t b : data)
    crc = static_cast<std::uint16_t>((crc << 8) ^ detail::kCrc16Table[((crc >> 8) ^ b) & 0xFFu]);
  return crc;
}

/// Packs a quaternion frame; returns the number of bytes written
/// (kQuaternionFrameSize).
constexpr std::size_t pack(const Frame& f, std::span<std::uint8_t, kQuaternionFrameSize> out) {
  std::uint8_t* p = out.data();
  p[0] = kSync;
  p[1] = static_cast<std::uint8_t>((kVersion << 4) |
                                   static_cast<std::uint8_t>(PayloadType::kQuaternion));
  p[2] = f.node_id;
  p[3] = static_cast<std::uint8_t>(kQuaternionPayloadSize);
  detail::put_u16(p + 4, f.counter);
  detail::put_u16(p + 6, f.flags);
  detail::put_u32(p + 8, f.timestamp_us);
  for (std::size_t i = 0; i < 4; ++i)
    detail::put_u32(p + 12 + 4 * i, std::bit_cast<std::uint32_t>(f.quat[i]));
  const std::uint16_t crc = crc16_ccitt(out.first(kHeaderSize + kQuaternionPayloadSize));
  p[28] = static_cast<std::uint8_t>(crc >> 8);
  p[29] = static_cast<std::uint8_t>(crc);
  return kQuaternionFrameSize;
}

/// Packs a raw-sample frame; returns the number of bytes written
/// (kRawFrameSize). Full-scale codes above 3 are masked to two bits.
constexpr std::size_t pack(const RawFrame& f, std::span<std::uint8_t, kRawFrameSize> out) {
  std::uint8_t* p = out.data();
  p[0] = kSync;
  p[1] = static_cast<std::uint8_t>((kVersion << 4) |
                                   static_cast<std::uint8_t>(PayloadType::kRawSample));
  p[2] = f.node_id;
  p[3] = static_cast<std::uint8_t>(kRawPayloadSize);
  detail::put_u16(p + 4, f.counter);
  detail::put_u16(p + 6, f.flags);
  detail::put_u32(p + 8, f.timestamp_us);
  for (std::size_t i = 0; i < 3; ++i) {
    detail::put_u16(p + 12 + 2 * i, static_cast<std::uint16_t>(f.gyr[i]));
    detail::put_u16(p + 18 + 2 * i, static_cast<std::uint16_t>(f.acc[i]));
    detail::put_u16(p + 24 + 2 * i, static_cast<std::uint16_t>(f.mag[i]));
  }
  p[30] = static_cast<std::uint8_t>((f.mag_valid ? 1u : 0u) | ((f.gyro_fs & 3u) << 1) |
                                    ((f.accel_fs & 3u) << 3));
  p[31] = 0;
  const std::uint16_t crc = crc16_ccitt(out.first(kHeaderSize + kRawPayloadSize));
  p[32] = static_cast<std::uint8_t>(crc >> 8);
  p[33] = static_cast<std::uint8_t>(crc);
  return kRawFrameSize;
}

enum class DecodeError : std::uint8_t {
  kNone,
  kTooShort,    // fewer bytes than a header, or than the header's length says
  kBadSync,     // first byte is not 0xA5: not at a frame boundary
  kBadVersion,  // a protocol version this decoder does not know
  kBadType,     // a payload type this decoder does not know
  kBadLength,   // payload length does not match the payload type
  kBadCrc,      // corrupted on the wire
};

constexpr const char* to_string(DecodeError e) {
  switch (e) {
    case DecodeError::kNone:
      return "ok";
    case DecodeError::kTooShort:
      return "too short";
    case DecodeError::kBadSync:
      return "bad sync byte";
    case DecodeError::kBadVersion:
      return "unknown version";
    case DecodeError::kBadType:
      return "unknown payload type";
    case DecodeError::kBadLength:
      return "payload length does not match its type";
    case DecodeError::kBadCrc:
      return "CRC mismatch";
  }
  return "?";
}

struct DecodeResult {
  DecodeError error = DecodeError::kNone;
  PayloadType type = PayloadType::kQuaternion;
  Frame frame;           // a quaternion frame (type kQuaternion)
  RawFrame raw;          // a raw-sample frame (type kRawSample)
  std::size_t size = 0;  // bytes of the frame, when the header was readable
  bool ok() const { return error == DecodeError::kNone; }
};

/// Decodes the frame at the start of `in` (trailing bytes are the next
/// node's frame and are left alone; `size` says where it starts).
constexpr DecodeResult decode(std::span<const std::uint8_t> in) {
  DecodeResult r;
  if (in.size() < kHeaderSize) {
    r.error = DecodeError::kTooShort;
    return r;
  }
  const std::uint8_t* p = in.data();
  if (p[0] != kSync) {
    r.error = DecodeError::kBadSync;
    return r;
  }
  if ((p[1] >> 4) != kVersion) {
    r.error = DecodeError::kBadVersion;
    return r;
  }
  const std::uint8_t type = p[1] & 0x0Fu;
  std::size_t payload = 0;
  if (type == static_cast<std::uint8_t>(PayloadType::kQuaternion)) {
    payload = kQuaternionPayloadSize;
  } else if (type == static_cast<std::uint8_t>(PayloadType::kRawSample)) {
    payload = kRawPayloadSize;
  } else {
    r.error = DecodeError::kBadType;
    return r;
  }
  r.type = static_cast<PayloadType>(type);
  if (p[3] != payload) {
    r.error = DecodeError::kBadLength;
    return r;
  }
  const std::size_t size = kHeaderSize + payload + kCrcSize;
  r.size = size;
  if (in.size() < size) {
    r.error = DecodeError::kTooShort;
    return r;
  }
  if (crc16_ccitt(in.first(size)) != 0) {
    r.error = DecodeError::kBadCrc;
    return r;
  }
  if (r.type == PayloadType::kQuaternion) {
    r.frame.node_id = p[2];
    r.frame.counter = detail::get_u16(p + 4);
    r.frame.flags = detail::get_u16(p + 6);
    r.frame.timestamp_us = detail::get_u32(p + 8);
    for (std::size_t i = 0; i < 4; ++i)
      r.frame.quat[i] = std::bit_cast<float>(detail::get_u32(p + 12 + 4 * i));
    return r;
  }
  r.raw.node_id = p[2];
  r.raw.counter = detail::get_u16(p + 4);
  r.raw.flags = detail::get_u16(p + 6);
  r.raw.timestamp_us = detail::get_u32(p + 8);
  for (std::size_t i = 0; i < 3; ++i) {
    r.raw.gyr[i] = static_cast<std::int16_t>(detail::get_u16(p + 12 + 2 * i));
    r.raw.acc[i] = static_cast<std::int16_t>(detail::get_u16(p + 18 + 2 * i));
    r.raw.mag[i] = static_cast<std::int16_t>(detail::get_u16(p + 24 + 2 * i));
  }
  r.raw.mag_valid = (p[30] & 1u) != 0;
  r.raw.gyro_fs = static_cast<std::uint8_t>((p[30] >> 1) & 3u);
  r.raw.accel_fs = static_cast<std::uint8_t>((p[30] >> 3) & 3u);
  return r;
}

/// Follows one node's sample counter across frames (the hub keeps one per
/// node): says how many frames were lost before this one, or that the
/// counter went back (a repeated frame, or the node restarted).
class CounterTracker {
 public:
  enum class Status : std::uint8_t { kFirst, kInOrder, kGap, kBackwards };
  struct Result {
    Status status = Status::kFirst;
    std::uint16_t missed = 0;  // frames lost before this one (kGap)
  };

  constexpr Result observe(std::uint16_t counter) {
    Result r;
    if (!have_last_) {
      have_last_ = true;
      last_ = counter;
      return r;
    }
    // Distance modulo 2^16: up to half the range ahead is a forward step
    // (with losses); anything else, including zero, went back.
    const auto ahead = static_cast<std::uint16_t>(counter - last_);
    if (ahead == 0 || ahead > 0x8000u) {
      r.status = Status::kBackwards;
      return r;  // last_ kept: the stream goes on from the newest frame seen
    }
    last_ = counter;
    r.missed = static_cast<std::uint16_t>(ahead - 1);
    r.status = r.missed == 0 ? Status::kInOrder : Status::kGap;
    return r;
  }
  constexpr void reset() { have_last_ = false; }

 private:
  std::uint16_t last_ = 0;
  bool have_last_ = false;
};

}  // namespace mimu::proto
