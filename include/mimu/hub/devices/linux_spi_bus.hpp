// RegisterBus over Linux spidev (/dev/spidevB.C) for InvenSense-style SPI
// register access: the first byte is the register address with bit 7 set for
// a read, then the data, all in one chip-select (one SPI_IOC_MESSAGE).
#pragma once

#include <cstdint>
#include <string>

#include "mimu/hub/devices/register_bus.hpp"

namespace mimu::hub {

class LinuxSpiBus : public RegisterBus {
 public:
  /// Opens `device` and sets SPI mode (0..3) and the clock. Throws
  /// DeviceError naming the device file and the OS error.
  LinuxSpiBus(std::string device, std::uint32_t speed_hz = 8'000'000, std::uint8_t mode = 3);
  ~LinuxSpiBus() override;
  LinuxSpiBus(const LinuxSpiBus&) = delete;
  LinuxSpiBus& operator=(const LinuxSpiBus&) = delete;

  std::string describe() const override;
  void write(std::uint8_t reg, std::span<const std::uint8_t> data) override;
  void read(std::uint8_t reg, std::span<std::uint8_t> out) override;

 private:
  void transfer(std::uint8_t* tx, std::uint8_t* rx, std::size_t n, const char* what);
  std::string device_;
  std::uint32_t speed_hz_;
  std::uint8_t mode_;
  int fd_ = -1;
};

}  // namespace mimu::hub
