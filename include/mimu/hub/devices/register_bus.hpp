// The small register-bus interface the sensor drivers are written against
//: a device's 8-bit register file, read and written one register
// or in bursts. Back ends: Linux i2c-dev (linux_i2c_bus.hpp), Linux spidev
// (linux_spi_bus.hpp) and the datasheet register maps of the simulated chips
// (simulated_registers.hpp).
#pragma once

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>

namespace mimu::hub {

/// A bus transfer failed, or a device answered with something it must not
/// (a wrong WHO_AM_I, a reset that never completes). what() names the bus,
/// the device address and, where there is one, the value read.
class DeviceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class RegisterBus {
 public:
  virtual ~RegisterBus() = default;
  /// "/dev/i2c-1 address 0x68", "/dev/spidev0.0 (mode 3, 8 MHz)": for messages.
  virtual std::string describe() const = 0;
  /// Writes data[0] to `reg`, data[1] to reg + 1, ... (the device's auto-increment).
  virtual void write(std::uint8_t reg, std::span<const std::uint8_t> data) = 0;
  /// Burst read starting at `reg` (a FIFO data register repeats instead of
  /// incrementing: that is the device's business, not the bus's).
  virtual void read(std::uint8_t reg, std::span<std::uint8_t> out) = 0;

  std::uint8_t read_u8(std::uint8_t reg) {
    std::uint8_t v = 0;
    read(reg, std::span<std::uint8_t>(&v, 1));
    return v;
  }
  void write_u8(std::uint8_t reg, std::uint8_t value) {
    write(reg, std::span<const std::uint8_t>(&value, 1));
  }
};

}  // namespace mimu::hub
