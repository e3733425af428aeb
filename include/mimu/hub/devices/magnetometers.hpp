// Magnetometer drivers: the AK8975 inside the MPU-9150 (reached through the
// MPU's I2C bypass) and the MEMSIC MMC3416 of the improved node. Both take a
// measurement on request (start()) and report it when done (read()).
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "mimu/hub/devices/invensense_imu.hpp"
#include "mimu/hub/devices/register_bus.hpp"

namespace mimu::hub {

class Ak8975 {
 public:
  Ak8975(RegisterBus& bus, Delay delay = sleeping_delay());
  /// Checks the device id (WIA 0x48), reads the fuse-ROM sensitivity
  /// adjustment and powers down. DeviceError names the bus and the value read.
  void init();
  /// Starts one measurement (single measurement mode; ~7-9 ms).
  void start();
  /// The field in uT when a measurement is ready (nullopt otherwise, or on
  /// magnetic overflow: a field beyond the +-1229 uT range).
  std::optional<math::Vec3<double>> read();
  const std::array<double, 3>& adjustment() const { return adj_; }
  bool overflowed() const { return overflow_; }

 private:
  RegisterBus& bus_;
  Delay delay_;
  std::array<double, 3> adj_{1.0, 1.0, 1.0};
  bool overflow_ = false;
};

class Mmc3416 {
 public:
  Mmc3416(RegisterBus& bus, Delay delay = sleeping_delay());
  /// Checks the product id (0x06), resets, magnetises with SET, picks the
  /// resolution whose measurement time allows `rate_hz` and measures the
  /// bridge offset with a SET/RESET pair.
  void init(double rate_hz);
  /// The resolution for `rate_hz`; throws for rates above ~830 Hz.
  static int mode_for_rate(double rate_hz);
  void start();
  std::optional<math::Vec3<double>> read();  // uT, offset removed
  int mode() const { return mode_; }
  const math::Vec3<double>& offset_ut() const { return offset_; }

 private:
  math::Vec3<double> measure_now();
  RegisterBus& bus_;
  Delay delay_;
  int mode_ = 0;
  math::Vec3<double> offset_ = math::Vec3<double>::Zero();
};

}  // namespace mimu::hub
