// The daisy-chain frame (include/mimu/proto/daisy_chain.hpp) on the host:
// the CRC against its published check value, pack/decode round trips, every
// decode error, and the per-node counter tracking the hub does. The same
// header packs the frames on the node (firmware_test decodes those).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string_view>
#include <vector>

#include "mimu/proto/daisy_chain.hpp"

namespace mimu::proto {
namespace {

using Bytes = std::array<std::uint8_t, kQuaternionFrameSize>;

Bytes packed(const Frame& f) {
  Bytes b{};
  EXPECT_EQ(pack(f, b), kQuaternionFrameSize);
  return b;
}

TEST(Proto, Crc16CcittFalseCheckValue) {
  // The catalogue check value of CRC-16/CCITT-FALSE over "123456789".
  constexpr std::string_view s = "123456789";
  std::vector<std::uint8_t> b(s.begin(), s.end());
  EXPECT_EQ(crc16_ccitt(b), 0x29B1);
  static_assert(crc16_ccitt(std::span<const std::uint8_t>{}) == 0xFFFF);
}

TEST(Proto, FrameSizeFitsSevenNodesAt1kHzOnA4MbitChain) {
  EXPECT_EQ(kQuaternionFrameSize, 30u);
  EXPECT_LT(7.0 * kQuaternionFrameSize * 8 * 1000, 4e6);
}

TEST(Proto, RoundTripKeepsEveryFieldBitExact) {
  std::mt19937 rng(9);
  std::uniform_int_distribution<std::uint32_t> u32;
  std::uniform_real_distribution<float> q(-1.0f, 1.0f);
  for (int i = 0; i < 1000; ++i) {
    Frame f;
    f.node_id = static_cast<std::uint8_t>(u32(rng));
    f.counter = static_cast<std::uint16_t>(u32(rng));
    f.flags = static_cast<std::uint16_t>(u32(rng));
    f.timestamp_us = u32(rng);
    for (auto& c : f.quat) c = q(rng);
    const Bytes b = packed(f);
    const auto d = decode(b);
    ASSERT_TRUE(d.ok()) << to_string(d.error);
    EXPECT_EQ(d.size, kQuaternionFrameSize);
    EXPECT_EQ(d.frame, f);
    EXPECT_EQ(crc16_ccitt(b), 0);  // the CRC is stored so the whole frame checks to zero
  }
}

TEST(Proto, LayoutIsLittleEndianWithABigEndianCrc) {
  Frame f;
  f.node_id = 3;
  f.counter = 0x1234;
  f.flags = 0x0050;
  f.timestamp_us = 0xA1B2C3D4;
  f.quat = {1.0f, -2.0f, 0.5f, 0.0f};
  const Bytes b = packed(f);
  EXPECT_EQ(b[0], kSync);
  EXPECT_EQ(b[1], 0x11);  // version 1, quaternion payload
  EXPECT_EQ(b[2], 3);
  EXPECT_EQ(b[3], 16);
  EXPECT_EQ(b[4], 0x34);
  EXPECT_EQ(b[5], 0x12);
  EXPECT_EQ(b[6], 0x50);
  EXPECT_EQ(b[8], 0xD4);
  EXPECT_EQ(b[11], 0xA1);
  // 1.0f is 0x3F800000, stored low byte first.
  EXPECT_EQ(b[12], 0x00);
  EXPECT_EQ(b[15], 0x3F);
  const std::uint16_t crc = crc16_ccitt(std::span<const std::uint8_t>(b.data(), 28));
  EXPECT_EQ(b[28], crc >> 8);
  EXPECT_EQ(b[29], crc & 0xFF);
}

TEST(Proto, NonFiniteQuaternionsTravelUnchanged) {
  Frame f;
  f.quat = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(), -0.0f,
            std::numeric_limits<float>::denorm_min()};
  const auto d = decode(packed(f));
  ASSERT_TRUE(d.ok());
  EXPECT_TRUE(std::isnan(d.frame.quat[0]));
  EXPECT_TRUE(std::isinf(d.frame.quat[1]));
  EXPECT_TRUE(std::signbit(d.frame.quat[2]));
  EXPECT_EQ(d.frame.quat[3], std::numeric_limits<float>::denorm_min());
}

TEST(Proto, DecodeErrors) {
  Frame f;
  f.counter = 7;
  const Bytes good = packed(f);
  auto with = [&](std::size_t i, std::uint8_t v) {
    Bytes b = good;
    b[i] = v;
    return b;
  };
  EXPECT_EQ(decode(std::span<const std::uint8_t>(good.data(), 5)).error, DecodeError::kTooShort);
  EXPECT_EQ(decode(std::span<const std::uint8_t>(good.data(), 29)).error, DecodeError::kTooShort);
  EXPECT_EQ(decode(with(0, 0x5A)).error, DecodeError::kBadSync);
  EXPECT_EQ(decode(with(1, 0x21)).error, DecodeError::kBadVersion);
  EXPECT_EQ(decode(with(1, 0x12)).error, DecodeError::kBadType);
  EXPECT_EQ(decode(with(3, 12)).error, DecodeError::kBadLength);
  EXPECT_EQ(decode(with(20, good[20] ^ 0x01)).error, DecodeError::kBadCrc);
  EXPECT_EQ(decode(with(29, good[29] ^ 0x80)).error, DecodeError::kBadCrc);
  for (auto e :
       {DecodeError::kNone, DecodeError::kTooShort, DecodeError::kBadSync, DecodeError::kBadVersion,
        DecodeError::kBadType, DecodeError::kBadLength, DecodeError::kBadCrc})
    EXPECT_STRNE(to_string(e), "?");
}

TEST(Proto, CrcCatchesEverySingleAndDoubleBitError) {
  Frame f;
  f.node_id = 5;
  f.quat = {0.7f, 0.1f, -0.7f, 0.05f};
  const Bytes good = packed(f);
  // CRC-16/CCITT detects all 1- and 2-bit errors in frames this short.
  for (std::size_t i = 0; i < 8 * good.size(); ++i) {
    for (std::size_t j = i; j < 8 * good.size(); ++j) {
      Bytes b = good;
      b[i / 8] ^= static_cast<std::uint8_t>(1u << (i % 8));
      if (j != i) b[j / 8] ^= static_cast<std::uint8_t>(1u << (j % 8));
      ASSERT_FALSE(decode(b).ok()) << "bits " << i << ", " << j;
    }
  }
}

TEST(Proto, ChainOfFramesDecodesOneAfterAnother) {
  // One SPI transfer carries each node's frame back to back.
  std::vector<std::uint8_t> chain;
  for (std::uint8_t node = 0; node < 7; ++node) {
    Frame f;
    f.node_id = node;
    f.counter = 100;
    const Bytes b = packed(f);
    chain.insert(chain.end(), b.begin(), b.end());
  }
  std::span<const std::uint8_t> rest(chain);
  for (std::uint8_t node = 0; node < 7; ++node) {
    const auto d = decode(rest);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d.frame.node_id, node);
    rest = rest.subspan(d.size);
  }
  EXPECT_TRUE(rest.empty());
}

TEST(Proto, CounterTrackerFindsGapsWrapsAndRepeats) {
  using S = CounterTracker::Status;
  CounterTracker t;
  EXPECT_EQ(t.observe(65533).status, S::kFirst);
  EXPECT_EQ(t.observe(65534).status, S::kInOrder);
  EXPECT_EQ(t.observe(65535).status, S::kInOrder);
  EXPECT_EQ(t.observe(0).status, S::kInOrder);  // wraps
  auto r = t.observe(5);
  EXPECT_EQ(r.status, S::kGap);
  EXPECT_EQ(r.missed, 4);
  EXPECT_EQ(t.observe(5).status, S::kBackwards);  // repeated frame
  EXPECT_EQ(t.observe(3).status, S::kBackwards);  // late frame
  EXPECT_EQ(t.observe(6).status, S::kInOrder);    // the stream goes on from 5
  r = t.observe(static_cast<std::uint16_t>(6 + 0x8000));
  EXPECT_EQ(r.status, S::kGap);  // half the range ahead is still forward
  EXPECT_EQ(r.missed, 0x7FFF);
  t.reset();
  EXPECT_EQ(t.observe(42).status, S::kFirst);
}

}  // namespace
}  // namespace mimu::proto
