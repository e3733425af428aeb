#include "mimu/hub/devices/linux_spi_bus.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/spi/spidev.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

namespace mimu::hub {

LinuxSpiBus::LinuxSpiBus(std::string device, std::uint32_t speed_hz, std::uint8_t mode)
    : device_(std::move(device)), speed_hz_(speed_hz), mode_(mode) {
  if (mode > 3) throw DeviceError(fmt::format("{}: SPI mode {} is not 0..3", device_, mode));
  fd_ = ::open(device_.c_str(), O_RDWR | O_CLOEXEC);
  if (fd_ < 0) {
    const int e = errno;
    throw DeviceError(fmt::format("{}: cannot open SPI device: {}{}", device_, std::strerror(e),
                                  e == ENOENT ? " (is spidev enabled for this chip select?)" : ""));
  }
  std::uint8_t m = mode;
  std::uint8_t bits = 8;
  if (::ioctl(fd_, SPI_IOC_WR_MODE, &m) < 0 || ::ioctl(fd_, SPI_IOC_WR_BITS_PER_WORD, &bits) < 0 ||
      ::ioctl(fd_, SPI_IOC_WR_MAX_SPEED_HZ, &speed_hz_) < 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw DeviceError(fmt::format("{}: cannot set SPI mode {} at {} Hz: {}", device_, mode,
                                  speed_hz, std::strerror(e)));
  }
}

LinuxSpiBus::~LinuxSpiBus() {
  if (fd_ >= 0) ::close(fd_);
}

std::string LinuxSpiBus::describe() const {
  return fmt::format("{} (mode {}, {} Hz)", device_, mode_, speed_hz_);
}

void LinuxSpiBus::transfer(std::uint8_t* tx, std::uint8_t* rx, std::size_t n, const char* what) {
  spi_ioc_transfer t{};
  t.tx_buf = reinterpret_cast<std::uintptr_t>(tx);
  t.rx_buf = reinterpret_cast<std::uintptr_t>(rx);
  t.len = static_cast<__u32>(n);
  t.speed_hz = speed_hz_;
  t.bits_per_word = 8;
  if (::ioctl(fd_, SPI_IOC_MESSAGE(1), &t) < 0)
    throw DeviceError(fmt::format("{}: {} failed: {}", describe(), what, std::strerror(errno)));
}

void LinuxSpiBus::write(std::uint8_t reg, std::span<const std::uint8_t> data) {
  std::vector<std::uint8_t> tx(data.size() + 1), rx(data.size() + 1);
  tx[0] = static_cast<std::uint8_t>(reg & 0x7Fu);
  std::memcpy(tx.data() + 1, data.data(), data.size());
  transfer(tx.data(), rx.data(), tx.size(), "register write");
}

void LinuxSpiBus::read(std::uint8_t reg, std::span<std::uint8_t> out) {
  std::vector<std::uint8_t> tx(out.size() + 1, 0), rx(out.size() + 1);
  tx[0] = static_cast<std::uint8_t>(reg | 0x80u);
  transfer(tx.data(), rx.data(), tx.size(), "register read");
  std::memcpy(out.data(), rx.data() + 1, out.size());
}

}  // namespace mimu::hub
