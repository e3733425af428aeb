#include "mimu/hub/devices/linux_i2c_bus.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

namespace mimu::hub {

LinuxI2cBus::LinuxI2cBus(std::string device, std::uint8_t address)
    : device_(std::move(device)), address_(address) {
  if (address > 0x7F)
    throw DeviceError(
        fmt::format("{}: I2C address 0x{:02x} is not a 7-bit address", device_, address));
  fd_ = ::open(device_.c_str(), O_RDWR | O_CLOEXEC);
  if (fd_ < 0) {
    const int e = errno;
    throw DeviceError(
        fmt::format("{}: cannot open I2C adapter for address 0x{:02x}: {}{}", device_, address,
                    std::strerror(e),
                    e == ENOENT ? " (is the i2c-dev module loaded and the bus enabled?)" : ""));
  }
  if (::ioctl(fd_, I2C_SLAVE, static_cast<unsigned long>(address)) < 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw DeviceError(
        fmt::format("{}: cannot select address 0x{:02x}: {}", device_, address, std::strerror(e)));
  }
}

LinuxI2cBus::~LinuxI2cBus() {
  if (fd_ >= 0) ::close(fd_);
}

std::string LinuxI2cBus::describe() const {
  return fmt::format("{} address 0x{:02x}", device_, address_);
}

void LinuxI2cBus::write(std::uint8_t reg, std::span<const std::uint8_t> data) {
  std::vector<std::uint8_t> buf(data.size() + 1);
  buf[0] = reg;
  std::memcpy(buf.data() + 1, data.data(), data.size());
  i2c_msg msg{address_, 0, static_cast<__u16>(buf.size()), buf.data()};
  i2c_rdwr_ioctl_data x{&msg, 1};
  if (::ioctl(fd_, I2C_RDWR, &x) < 0)
    throw DeviceError(fmt::format("{}: write of {} byte(s) to register 0x{:02x} failed: {}",
                                  describe(), data.size(), reg, std::strerror(errno)));
}

void LinuxI2cBus::read(std::uint8_t reg, std::span<std::uint8_t> out) {
  std::uint8_t r = reg;
  i2c_msg msgs[2] = {{address_, 0, 1, &r},
                     {address_, I2C_M_RD, static_cast<__u16>(out.size()), out.data()}};
  i2c_rdwr_ioctl_data x{msgs, 2};
  if (::ioctl(fd_, I2C_RDWR, &x) < 0)
    throw DeviceError(fmt::format("{}: read of {} byte(s) from register 0x{:02x} failed: {}",
                                  describe(), out.size(), reg, std::strerror(errno)));
}

}  // namespace mimu::hub
