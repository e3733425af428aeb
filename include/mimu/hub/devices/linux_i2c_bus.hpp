// RegisterBus over Linux i2c-dev (/dev/i2c-N): one device address on one
// adapter. A register read is one I2C_RDWR transaction (write the register
// address, repeated start, read), so no other master can slip in between.
#pragma once

#include <cstdint>
#include <string>

#include "mimu/hub/devices/register_bus.hpp"

namespace mimu::hub {

class LinuxI2cBus : public RegisterBus {
 public:
  /// Opens `device` (e.g. "/dev/i2c-1") for the 7-bit `address`. Throws
  /// DeviceError naming the device file and the OS error (a missing
  /// /dev/i2c-N usually means the i2c-dev module is not loaded).
  LinuxI2cBus(std::string device, std::uint8_t address);
  ~LinuxI2cBus() override;
  LinuxI2cBus(const LinuxI2cBus&) = delete;
  LinuxI2cBus& operator=(const LinuxI2cBus&) = delete;

  std::string describe() const override;
  void write(std::uint8_t reg, std::span<const std::uint8_t> data) override;
  void read(std::uint8_t reg, std::span<std::uint8_t> out) override;

 private:
  std::string device_;
  std::uint8_t address_;
  int fd_ = -1;
};

}  // namespace mimu::hub
