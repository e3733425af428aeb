// The node's calibration record as a compact binary image for its 256-byte
// EEPROM (the paper's PCA9501, section 2.1: "these calibration parameters are
// stored on sensor node", section 4.2). docs/calibration.md has the byte
// layout. The image is checked before anything in it is used: a foreign,
// truncated, corrupted (CRC) or out-of-range image is refused, so a node
// never runs on garbage; it runs uncalibrated and says so.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mimu/sensor/calibration.hpp"

namespace mimu::sensor {

inline constexpr std::array<std::uint8_t, 4> kImageMagic = {'M', 'C', 'A', 'L'};
inline constexpr std::uint8_t kImageVersion = 1;
inline constexpr std::size_t kImageStringSize = 24;  // sensor_model and date, NUL-padded
inline constexpr std::size_t kImageSize = 210;       // version 1, CRC included
inline constexpr std::size_t kEepromSize = 256;      // PCA9501
static_assert(kImageSize <= kEepromSize);

/// Encodes `cal` (S and b as float32). Throws std::invalid_argument when a
/// string is longer than kImageStringSize bytes, holds a byte outside
/// printable ASCII, or a value does not fit a finite float32.
std::vector<std::uint8_t> encode_calibration_image(const NodeCalibration& cal);

/// Why an image was refused; kNone for an accepted one.
enum class ImageError {
  kNone,
  kForeign,    // magic does not match: not a mimu calibration image
  kVersion,    // a version this build does not read
  kTruncated,  // fewer bytes than the header announces
  kLength,     // length field disagrees with the version's layout
  kCrc,        // CRC mismatch: corrupted
  kBadValue,   // decodes, but a value is non-finite, S singular or a string unprintable
};

/// The outcome of loading an image: either a calibration, or the node is
/// uncalibrated (identity S, zero b) with the reason.
struct ImageLoad {
  NodeCalibration calibration;  // identity when !calibrated
  bool calibrated = false;
  ImageError error = ImageError::kNone;
  std::string message;  // what was wrong, for people
};

/// Decodes and checks an image; never throws for bad bytes.
ImageLoad decode_calibration_image(std::span<const std::uint8_t> image);

/// Writes / reads an image file. read_calibration_image throws
/// std::runtime_error "<file>: <reason>; node left uncalibrated" for a
/// refused image.
void write_calibration_image(const std::string& path, const NodeCalibration& cal);
NodeCalibration read_calibration_image(const std::string& path);

/// Reads a calibration from a JSON file or an EEPROM image, chosen by the
/// magic (an image starts with "MCAL") or the .bin extension: what
/// `--calibration FILE` accepts.
NodeCalibration read_calibration_file(const std::string& path);

}  // namespace mimu::sensor
