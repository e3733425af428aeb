#include "mimu/hub/devices/magnetometers.hpp"

#include <fmt/format.h>

#include <stdexcept>

#include "mimu/hub/devices/sensor_registers.hpp"

namespace mimu::hub {
namespace ak = reg::ak8975;
namespace mmc = reg::mmc3416;

Ak8975::Ak8975(RegisterBus& bus, Delay delay)
    : bus_(bus), delay_(delay ? std::move(delay) : sleeping_delay()) {}

void Ak8975::init() {
  const std::uint8_t id = bus_.read_u8(ak::kWia);
  if (id != ak::kWiaValue)
    throw DeviceError(fmt::format("AK8975 on {}: WIA (0x{:02x}) is 0x{:02x}, expected 0x{:02x}",
                                  bus_.describe(), ak::kWia, id, ak::kWiaValue));
  bus_.write_u8(ak::kCntl, ak::kModePowerDown);
  delay_(std::chrono::microseconds(100));
  bus_.write_u8(ak::kCntl, ak::kModeFuseRom);
  delay_(std::chrono::microseconds(100));
  std::array<std::uint8_t, 3> asa{};
  bus_.read(ak::kAsax, asa);
  bus_.write_u8(ak::kCntl, ak::kModePowerDown);
  delay_(std::chrono::microseconds(100));
  // Datasheet: H_adj = H * ((ASA - 128) * 0.5 / 128 + 1).
  for (int i = 0; i < 3; ++i) adj_[i] = (static_cast<double>(asa[i]) - 128.0) * 0.5 / 128.0 + 1.0;
}

void Ak8975::start() {
  bus_.write_u8(ak::kCntl, ak::kModeSingle);
}

std::optional<math::Vec3<double>> Ak8975::read() {
  if ((bus_.read_u8(ak::kSt1) & ak::kDrdy) == 0) return std::nullopt;
  std::array<std::uint8_t, 7> b{};  // HXL..HZH, ST2 (reading ST2 ends the read)
  bus_.read(ak::kHxl, b);
  overflow_ = (b[6] & ak::kHofl) != 0;
  if (overflow_) return std::nullopt;
  math::Vec3<double> h;
  for (int i = 0; i < 3; ++i) {
    const auto raw = static_cast<std::int16_t>(b[2 * i] | (b[2 * i + 1] << 8));
    h[i] = raw * ak::kMicroteslaPerLsb * adj_[static_cast<std::size_t>(i)];
  }
  return h;
}

Mmc3416::Mmc3416(RegisterBus& bus, Delay delay)
    : bus_(bus), delay_(delay ? std::move(delay) : sleeping_delay()) {}

int Mmc3416::mode_for_rate(double rate_hz) {
  // The slowest (least noisy) mode whose measurement fits the period, with
  // 20% margin for the read itself.
  for (int m = 0; m < 4; ++m)
    if (mmc::kModes[m].time_s * 1.2 <= 1.0 / rate_hz) return m;
  throw std::invalid_argument(fmt::format(
      "MMC3416: {} Hz is faster than its fastest measurement (1.2 ms, 12 bit)", rate_hz));
}

void Mmc3416::init(double rate_hz) {
  const std::uint8_t id = bus_.read_u8(mmc::kProductId);
  if (id != mmc::kProductIdValue)
    throw DeviceError(
        fmt::format("MMC3416 on {}: product id (0x{:02x}) is 0x{:02x}, expected 0x{:02x}",
                    bus_.describe(), mmc::kProductId, id, mmc::kProductIdValue));
  mode_ = mode_for_rate(rate_hz);
  bus_.write_u8(mmc::kCtrl1, mmc::kSwReset);
  delay_(std::chrono::milliseconds(5));
  bus_.write_u8(mmc::kCtrl1, static_cast<std::uint8_t>(mode_));
  // SET then RESET: the two readings of the same field have opposite signs
  // and the same bridge offset, so their mean is the offset. Each pulse
  // needs the charge pump refilled first (datasheet: ~50 ms).
  offset_.setZero();
  bus_.write_u8(mmc::kCtrl0, mmc::kRefill);
  delay_(std::chrono::milliseconds(50));
  bus_.write_u8(mmc::kCtrl0, mmc::kReset);
  delay_(std::chrono::microseconds(100));
  const math::Vec3<double> after_reset = measure_now();
  bus_.write_u8(mmc::kCtrl0, mmc::kRefill);
  delay_(std::chrono::milliseconds(50));
  bus_.write_u8(mmc::kCtrl0, mmc::kSet);
  delay_(std::chrono::microseconds(100));
  const math::Vec3<double> after_set = measure_now();
  offset_ = 0.5 * (after_set + after_reset);
}

math::Vec3<double> Mmc3416::measure_now() {
  start();
  for (int i = 0; i < 20; ++i) {
    if (auto h = read()) return *h + offset_;  // raw: read() subtracts the offset
    delay_(std::chrono::milliseconds(1));
  }
  throw DeviceError(fmt::format("MMC3416 on {}: measurement never completed (MEAS_DONE not set)",
                                bus_.describe()));
}

void Mmc3416::start() {
  bus_.write_u8(mmc::kCtrl0, mmc::kTm);
}

std::optional<math::Vec3<double>> Mmc3416::read() {
  if ((bus_.read_u8(mmc::kStatus) & mmc::kMeasDone) == 0) return std::nullopt;
  std::array<std::uint8_t, 6> b{};
  bus_.read(mmc::kXoutL, b);
  const mmc::Mode& m = mmc::kModes[mode_];
  const double zero = static_cast<double>(1 << (m.bits - 1));
  math::Vec3<double> h;
  for (int i = 0; i < 3; ++i) {
    const double counts = static_cast<double>(b[2 * i] | (b[2 * i + 1] << 8));
    h[i] = (counts - zero) / m.counts_per_gauss * 100.0;  // 1 G = 100 uT
  }
  return h - offset_;
}

}  // namespace mimu::hub
