#include "mimu/net/stream_payload.hpp"

#include <fmt/format.h>

#include <bit>
#include <cstring>

#include "mimu/hub/acquisition/frame.hpp"

namespace mimu::net {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the stream layout is little-endian; add byte swaps for this host");

template <typename T>
void put(std::vector<std::uint8_t>& out, T v) {
  const auto at = out.size();
  out.resize(at + sizeof(T));
  std::memcpy(out.data() + at, &v, sizeof(T));
}

template <typename T>
T get(std::span<const std::uint8_t> in, std::size_t at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof(T));
  return v;
}

}  // namespace

std::vector<std::uint8_t> encode_batch(const StreamBatch& batch) {
  if (batch.frames.empty() || batch.frames.size() > kStreamMaxFrames)
    throw PayloadError(fmt::format("stream batch: {} frames (1 to {} per message)",
                                   batch.frames.size(), kStreamMaxFrames));
  const std::size_t n = batch.frames.front().nodes.size();
  if (n == 0 || n > 255)
    throw PayloadError(fmt::format("stream batch: {} nodes per frame (1 to 255)", n));
  std::vector<std::uint8_t> out;
  out.reserve(kStreamHeaderSize +
              batch.frames.size() * (kStreamFrameHeaderSize + n * kStreamNodeSize));
  out.resize(4);
  std::memcpy(out.data(), "MIMQ", 4);
  put<std::uint8_t>(out, kStreamVersion);
  put<std::uint8_t>(out, static_cast<std::uint8_t>(n));
  put<std::uint16_t>(out, static_cast<std::uint16_t>(batch.frames.size()));
  put<std::uint32_t>(out, batch.seq);
  put<float>(out, batch.rate_hz);
  for (std::size_t f = 0; f < batch.frames.size(); ++f) {
    const StreamFrame& fr = batch.frames[f];
    if (fr.nodes.size() != n)
      throw PayloadError(fmt::format("stream batch: frame {} has {} nodes, frame 0 has {}", f,
                                     fr.nodes.size(), n));
    put<std::uint64_t>(out, fr.tick);
    put<std::int64_t>(out, fr.time_ns);
    for (const StreamNode& s : fr.nodes) {
      put<std::uint16_t>(out, s.counter);
      put<std::uint8_t>(out, s.status);
      put<std::uint8_t>(out, 0);
      put<std::uint32_t>(out, s.flags);
      put<std::int64_t>(out, s.device_time_ns);
      for (float q : s.quat) put<float>(out, q);
    }
  }
  return out;
}

StreamBatch decode_batch(std::span<const std::uint8_t> in) {
  if (in.size() < kStreamHeaderSize)
    throw PayloadError(fmt::format("stream message: {} bytes, shorter than the {}-byte header",
                                   in.size(), kStreamHeaderSize));
  if (std::memcmp(in.data(), "MIMQ", 4) != 0)
    throw PayloadError("stream message: bad magic (expected \"MIMQ\")");
  const auto version = get<std::uint8_t>(in, 4);
  if (version != kStreamVersion)
    throw PayloadError(
        fmt::format("stream message: version {} (this build reads {})", version, kStreamVersion));
  const std::size_t n = get<std::uint8_t>(in, 5);
  const std::size_t frames = get<std::uint16_t>(in, 6);
  if (n == 0) throw PayloadError("stream message: node count 0");
  if (frames == 0 || frames > kStreamMaxFrames)
    throw PayloadError(
        fmt::format("stream message: frame count {} (1 to {})", frames, kStreamMaxFrames));
  const std::size_t frame_size = kStreamFrameHeaderSize + n * kStreamNodeSize;
  if (in.size() != kStreamHeaderSize + frames * frame_size)
    throw PayloadError(fmt::format("stream message: {} bytes, but {} frames of {} nodes need {}",
                                   in.size(), frames, n, kStreamHeaderSize + frames * frame_size));
  StreamBatch b;
  b.seq = get<std::uint32_t>(in, 8);
  b.rate_hz = get<float>(in, 12);
  b.frames.resize(frames);
  std::size_t at = kStreamHeaderSize;
  for (StreamFrame& fr : b.frames) {
    fr.tick = get<std::uint64_t>(in, at);
    fr.time_ns = get<std::int64_t>(in, at + 8);
    at += kStreamFrameHeaderSize;
    fr.nodes.resize(n);
    for (StreamNode& s : fr.nodes) {
      s.counter = get<std::uint16_t>(in, at);
      s.status = get<std::uint8_t>(in, at + 2);
      s.flags = get<std::uint32_t>(in, at + 4);
      s.device_time_ns = get<std::int64_t>(in, at + 8);
      for (int k = 0; k < 4; ++k)
        s.quat[static_cast<std::size_t>(k)] =
            get<float>(in, at + 16 + 4 * static_cast<std::size_t>(k));
      at += kStreamNodeSize;
    }
  }
  return b;
}

StreamFrame to_stream_frame(const hub::Frame& frame) {
  StreamFrame f;
  f.tick = frame.tick;
  f.time_ns = frame.time_ns;
  f.nodes.resize(frame.nodes.size());
  for (std::size_t i = 0; i < frame.nodes.size(); ++i) {
    const hub::NodeFrame& nf = frame.nodes[i];
    StreamNode& s = f.nodes[i];
    s.counter = nf.raw.counter;
    s.status = static_cast<std::uint8_t>(nf.raw.status);
    s.flags = nf.filter_flags;
    s.device_time_ns = nf.raw.device_time_ns;
    for (int k = 0; k < 4; ++k)
      s.quat[static_cast<std::size_t>(k)] = static_cast<float>(nf.quat[k]);
  }
  return f;
}

}  // namespace mimu::net
