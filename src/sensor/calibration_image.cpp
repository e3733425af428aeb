#include "mimu/sensor/calibration_image.hpp"

#include <fmt/format.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>

// The CRC of the daisy-chain frames (header-only, no dependency of its own):
// CRC-16/CCITT-FALSE has Hamming distance 4 up to 32751 bits, so every 1-, 2-
// and 3-bit error in a 208-byte image is detected.
#include "mimu/proto/daisy_chain.hpp"

namespace mimu::sensor {
namespace {

// Byte offsets of layout version 1 (docs/calibration.md).
constexpr std::size_t kOffVersion = 4;
constexpr std::size_t kOffFlags = 5;
constexpr std::size_t kOffLength = 6;
constexpr std::size_t kOffNodeId = 8;
constexpr std::size_t kOffModel = 12;
constexpr std::size_t kOffDate = kOffModel + kImageStringSize;  // 36
constexpr std::size_t kOffTemp = kOffDate + kImageStringSize;   // 60
constexpr std::size_t kOffAxes = kOffTemp + 4;                  // 64: gyr, acc, mag
constexpr std::size_t kAxisBytes = std::size_t{12} * 4;         // S row-major, then b
constexpr std::size_t kOffCrc = kOffAxes + 3 * kAxisBytes;      // 208
static_assert(kOffCrc + 2 == kImageSize);
constexpr std::uint8_t kFlagTemperature = 0x01;

void put_u32(std::vector<std::uint8_t>& out, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i)
    out[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}

std::uint32_t get_u32(std::span<const std::uint8_t> in, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i)
    v |= static_cast<std::uint32_t>(in[at + static_cast<std::size_t>(i)]) << (8 * i);
  return v;
}

void put_f32(std::vector<std::uint8_t>& out, std::size_t at, double v, const char* what) {
  if (!std::isfinite(v) || std::abs(v) > std::numeric_limits<float>::max())
    throw std::invalid_argument(
        fmt::format("calibration image: {} = {} does not fit a float32", what, v));
  put_u32(out, at, std::bit_cast<std::uint32_t>(static_cast<float>(v)));
}

double get_f32(std::span<const std::uint8_t> in, std::size_t at) {
  return static_cast<double>(std::bit_cast<float>(get_u32(in, at)));
}

bool printable(unsigned char c) {
  return c >= 0x20 && c < 0x7f;
}

void put_string(std::vector<std::uint8_t>& out, std::size_t at, const std::string& s,
                const char* what) {
  if (s.size() > kImageStringSize)
    throw std::invalid_argument(fmt::format("calibration image: {} '{}' is longer than {} bytes",
                                            what, s, kImageStringSize));
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (!printable(static_cast<unsigned char>(s[i])))
      throw std::invalid_argument(
          fmt::format("calibration image: {} holds a byte outside printable ASCII", what));
    out[at + i] = static_cast<std::uint8_t>(s[i]);
  }
}

// NUL-padded; a string filling all bytes has no terminator. Returns false for
// a byte that is neither printable nor padding, or text after the padding.
bool get_string(std::span<const std::uint8_t> in, std::size_t at, std::string& s) {
  s.clear();
  bool ended = false;
  for (std::size_t i = 0; i < kImageStringSize; ++i) {
    const std::uint8_t c = in[at + i];
    if (c == 0) {
      ended = true;
    } else if (ended || !printable(c)) {
      return false;
    } else {
      s.push_back(static_cast<char>(c));
    }
  }
  return true;
}

void put_axis(std::vector<std::uint8_t>& out, std::size_t at, const AxisCalibration& a,
              const char* name) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      put_f32(out, at + 4 * static_cast<std::size_t>(3 * r + c), a.scale_misalignment()(r, c),
              name);
  for (int i = 0; i < 3; ++i)
    put_f32(out, at + 36 + 4 * static_cast<std::size_t>(i), a.bias()[i], name);
}

ImageLoad refuse(ImageError e, std::string message) {
  ImageLoad r;
  r.error = e;
  r.message = std::move(message);
  return r;
}

}  // namespace

std::vector<std::uint8_t> encode_calibration_image(const NodeCalibration& cal) {
  std::vector<std::uint8_t> out(kImageSize, 0);
  std::copy(kImageMagic.begin(), kImageMagic.end(), out.begin());
  out[kOffVersion] = kImageVersion;
  out[kOffFlags] = cal.has_temperature ? kFlagTemperature : 0;
  out[kOffLength] = static_cast<std::uint8_t>(kImageSize & 0xFFu);
  out[kOffLength + 1] = static_cast<std::uint8_t>(kImageSize >> 8);
  put_u32(out, kOffNodeId, cal.node_id);
  put_string(out, kOffModel, cal.sensor_model, "sensor_model");
  put_string(out, kOffDate, cal.date, "date");
  put_f32(out, kOffTemp, cal.has_temperature ? cal.temperature_c : 0.0, "temperature_c");
  put_axis(out, kOffAxes, cal.gyr, "gyr");
  put_axis(out, kOffAxes + kAxisBytes, cal.acc, "acc");
  put_axis(out, kOffAxes + 2 * kAxisBytes, cal.mag, "mag");
  const std::uint16_t crc = proto::crc16_ccitt(std::span<const std::uint8_t>(out).first(kOffCrc));
  out[kOffCrc] = static_cast<std::uint8_t>(crc >> 8);
  out[kOffCrc + 1] = static_cast<std::uint8_t>(crc & 0xFFu);
  return out;
}

ImageLoad decode_calibration_image(std::span<const std::uint8_t> in) {
  // Order matters for the message only: every check must pass.
  const std::size_t n_magic = std::min(in.size(), kImageMagic.size());
  if (!std::equal(in.begin(), in.begin() + static_cast<std::ptrdiff_t>(n_magic),
                  kImageMagic.begin()))
    return refuse(ImageError::kForeign, "not a mimu calibration image (magic is not \"MCAL\")");
  if (in.size() < kOffNodeId)
    return refuse(
        ImageError::kTruncated,
        fmt::format("truncated: {} bytes, the header alone needs {}", in.size(), kOffNodeId));
  if (in[kOffVersion] != kImageVersion)
    return refuse(ImageError::kVersion,
                  fmt::format("image version {} is not supported (this build reads {})",
                              in[kOffVersion], kImageVersion));
  const std::size_t length = in[kOffLength] | (static_cast<std::size_t>(in[kOffLength + 1]) << 8);
  if (length != kImageSize)
    return refuse(ImageError::kLength, fmt::format("length field says {} bytes, version {} has {}",
                                                   length, kImageVersion, kImageSize));
  if (in.size() < length)
    return refuse(ImageError::kTruncated,
                  fmt::format("truncated: {} of {} bytes", in.size(), length));
  // Bytes after the image (the rest of a 256-byte EEPROM dump) are ignored.
  const auto image = in.first(length);
  if (proto::crc16_ccitt(image) != 0)
    return refuse(ImageError::kCrc, "CRC mismatch: the image is corrupted");

  NodeCalibration cal;
  const std::uint8_t flags = image[kOffFlags];
  if ((flags & ~kFlagTemperature) != 0)
    return refuse(ImageError::kBadValue, fmt::format("unknown flag bits 0x{:02x}", flags));
  cal.node_id = get_u32(image, kOffNodeId);
  if (!get_string(image, kOffModel, cal.sensor_model))
    return refuse(ImageError::kBadValue, "sensor_model is not NUL-padded printable ASCII");
  if (!get_string(image, kOffDate, cal.date))
    return refuse(ImageError::kBadValue, "date is not NUL-padded printable ASCII");
  cal.has_temperature = (flags & kFlagTemperature) != 0;
  const double temp = get_f32(image, kOffTemp);
  if (!std::isfinite(temp)) return refuse(ImageError::kBadValue, "temperature is not finite");
  cal.temperature_c = cal.has_temperature ? temp : 0.0;
  const char* names[3] = {"gyr", "acc", "mag"};
  AxisCalibration* axes[3] = {&cal.gyr, &cal.acc, &cal.mag};
  for (std::size_t k = 0; k < 3; ++k) {
    const std::size_t at = kOffAxes + k * kAxisBytes;
    Eigen::Matrix3d s;
    Eigen::Vector3d b;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        s(r, c) = get_f32(image, at + 4 * static_cast<std::size_t>(3 * r + c));
    for (int i = 0; i < 3; ++i) b[i] = get_f32(image, at + 36 + 4 * static_cast<std::size_t>(i));
    try {
      *axes[k] = AxisCalibration(s, b);
    } catch (const std::invalid_argument& e) {
      return refuse(ImageError::kBadValue, fmt::format("{}: {}", names[k], e.what()));
    }
  }
  ImageLoad ok;
  ok.calibration = cal;
  ok.calibrated = true;
  return ok;
}

void write_calibration_image(const std::string& path, const NodeCalibration& cal) {
  const std::vector<std::uint8_t> img = encode_calibration_image(cal);
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error(fmt::format("{}: cannot write calibration image", path));
  out.write(reinterpret_cast<const char*>(img.data()), static_cast<std::streamsize>(img.size()));
  if (!out) throw std::runtime_error(fmt::format("{}: write failed", path));
}

namespace {

std::vector<std::uint8_t> read_bytes(const std::string& path, std::size_t limit) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open calibration file", path));
  std::vector<std::uint8_t> bytes;
  char c;
  while (bytes.size() < limit && in.get(c)) bytes.push_back(static_cast<std::uint8_t>(c));
  return bytes;
}

}  // namespace

NodeCalibration read_calibration_image(const std::string& path) {
  // An EEPROM holds 256 bytes; anything much larger is not an image dump.
  const std::vector<std::uint8_t> bytes = read_bytes(path, 4096);
  const ImageLoad r = decode_calibration_image(bytes);
  if (!r.calibrated)
    throw std::runtime_error(
        fmt::format("{}: calibration image refused: {}; node left uncalibrated", path, r.message));
  return r.calibration;
}

NodeCalibration read_calibration_file(const std::string& path) {
  const std::vector<std::uint8_t> head = read_bytes(path, kImageMagic.size());
  const bool magic = head.size() == kImageMagic.size() &&
                     std::equal(head.begin(), head.end(), kImageMagic.begin());
  if (magic || std::filesystem::path(path).extension() == ".bin")
    return read_calibration_image(path);
  return read_calibration_json(path);
}

}  // namespace mimu::sensor
