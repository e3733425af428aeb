// The recorded input sequence linked into the firmware (generated at build
// time by tools/make_sequence from a BROAD trial; never committed), and its
// conversion into filter samples, shared by the node and the host test so
// that both feed the filters the same bits.
#pragma once

#include <cstddef>
#include <cstdint>

#include "mimu/fusion/sample.hpp"

namespace mimu::fw {

/// One step as stored in flash: calibrated readings with the static gyro bias
/// already removed (the host chain's StaticGyroBias<float>, section 4.2), and
/// has_mag false where the magnetometer row repeats the previous one.
struct SequenceSample {
  std::int64_t t_ns;
  float gyr[3];  // rad/s
  float acc[3];  // m/s^2
  float mag[3];  // uT
  bool has_mag;
};

extern const SequenceSample kSequence[];
extern const std::size_t kSequenceLength;
extern const char kSequenceDescription[];

inline fusion::ImuSample<float> to_imu_sample(const SequenceSample& in) {
  fusion::ImuSample<float> s;
  s.t_ns = in.t_ns;
  s.gyr = math::Vec3<float>(in.gyr[0], in.gyr[1], in.gyr[2]);
  s.acc = math::Vec3<float>(in.acc[0], in.acc[1], in.acc[2]);
  s.mag = math::Vec3<float>(in.mag[0], in.mag[1], in.mag[2]);
  s.has_mag = in.has_mag;
  return s;
}

}  // namespace mimu::fw
