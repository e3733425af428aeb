#include "mimu/hub/devices/invensense_imu.hpp"

#include <fmt/format.h>

#include <array>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <thread>

#include "mimu/hub/devices/sensor_registers.hpp"
#include "mimu/math/units.hpp"

namespace mimu::hub {
namespace r = reg::invensense;

Delay sleeping_delay() {
  return [](std::chrono::microseconds d) { std::this_thread::sleep_for(d); };
}

int gyro_fs_code(int range_dps) {
  switch (range_dps) {
    case 250:
      return 0;
    case 500:
      return 1;
    case 1000:
      return 2;
    case 2000:
      return 3;
    default:
      throw std::invalid_argument(
          fmt::format("gyroscope range {} dps: choose 250, 500, 1000 or 2000", range_dps));
  }
}

int accel_fs_code(int range_g) {
  switch (range_g) {
    case 2:
      return 0;
    case 4:
      return 1;
    case 8:
      return 2;
    case 16:
      return 3;
    default:
      throw std::invalid_argument(
          fmt::format("accelerometer range {} g: choose 2, 4, 8 or 16", range_g));
  }
}

double gyro_lsb_per_dps(int code) {
  static constexpr std::array<double, 4> k = {131.0, 65.5, 32.8, 16.4};
  return k.at(static_cast<std::size_t>(code));
}

double accel_lsb_per_g(int code) {
  return 16384.0 / static_cast<double>(1 << code);
}

InvenSenseImu::Chip InvenSenseImu::mpu9150_chip() {
  Chip c;
  c.name = "MPU-9150";
  c.who_am_i = reg::mpu9150::kWhoAmIValue;
  c.temp_lsb_per_c = 340.0;
  c.temp_offset_c = 35.0;
  c.dlpf = {{1, 188.0}, {2, 98.0}, {3, 42.0}, {4, 20.0}, {5, 10.0}, {6, 5.0}};
  c.fifo_enable_bits = reg::mpu9150::kFifoAccel | reg::mpu9150::kFifoTemp | reg::mpu9150::kFifoGyro;
  c.fifo_size = reg::mpu9150::kFifoSize;
  c.enable_bypass = true;
  return c;
}

InvenSenseImu::Chip InvenSenseImu::icm20602_chip(bool on_spi) {
  Chip c;
  c.name = "ICM-20602";
  c.who_am_i = reg::icm20602::kWhoAmIValue;
  c.temp_lsb_per_c = 326.8;
  c.temp_offset_c = 25.0;
  c.dlpf = {{1, 176.0}, {2, 92.0}, {3, 41.0}, {4, 20.0}, {5, 10.0}, {6, 5.0}};
  c.fifo_enable_bits = reg::icm20602::kFifoAccel | reg::icm20602::kFifoGyro;
  c.fifo_size = reg::icm20602::kFifoSize;
  c.has_accel_dlpf = true;
  c.disable_i2c = on_spi;
  return c;
}

InvenSenseImu::InvenSenseImu(RegisterBus& bus, Chip chip, Delay delay)
    : bus_(bus), chip_(std::move(chip)), delay_(delay ? std::move(delay) : sleeping_delay()) {}

void InvenSenseImu::check_identity(const char* when) {
  const std::uint8_t id = bus_.read_u8(r::kWhoAmI);
  if (id != chip_.who_am_i)
    throw DeviceError(fmt::format("{} on {}: WHO_AM_I (0x{:02x}) {} is 0x{:02x}, expected 0x{:02x}",
                                  chip_.name, bus_.describe(), r::kWhoAmI, when, id,
                                  chip_.who_am_i));
}

void InvenSenseImu::init(const ImuConfig& config) {
  check_identity("before reset");
  bus_.write_u8(r::kPwrMgmt1, r::kDeviceReset);
  delay_(std::chrono::milliseconds(100));
  bool done = false;
  for (int i = 0; i < 10 && !done; ++i) {
    done = (bus_.read_u8(r::kPwrMgmt1) & r::kDeviceReset) == 0;
    if (!done) delay_(std::chrono::milliseconds(10));
  }
  if (!done)
    throw DeviceError(fmt::format("{} on {}: reset did not complete (DEVICE_RESET still set)",
                                  chip_.name, bus_.describe()));
  // Wake up on the gyro PLL (better than the internal oscillator).
  bus_.write_u8(r::kPwrMgmt1, r::kClkPll);
  if (chip_.disable_i2c) bus_.write_u8(r::kI2cIf, r::kI2cIfDis);
  if (chip_.enable_bypass) bus_.write_u8(r::kIntPinCfg, r::kBypassEn);
  delay_(std::chrono::milliseconds(50));
  check_identity("after reset");
  configure(config);
}

void InvenSenseImu::configure(const ImuConfig& c) {
  const int gfs = gyro_fs_code(c.gyro_range_dps);
  const int afs = accel_fs_code(c.accel_range_g);
  const double divisor = 1000.0 / c.rate_hz;
  const long n = std::lround(divisor);
  if (!(c.rate_hz > 0.0) || n < 1 || n > 256 || std::abs(divisor - static_cast<double>(n)) > 1e-9)
    throw std::invalid_argument(
        fmt::format("{}: rate {} Hz: must be 1000 / n Hz for n = 1..256 (1000, 500, 200, 100, ...)",
                    chip_.name, c.rate_hz));
  // Widest bandwidth that does not alias: below half the output rate.
  const DlpfSetting* dlpf = nullptr;
  for (const auto& d : chip_.dlpf) {
    const bool fits = c.dlpf_hz > 0.0 ? std::abs(d.gyro_bandwidth_hz - c.dlpf_hz) < 0.5
                                      : d.gyro_bandwidth_hz < 0.5 * c.rate_hz;
    if (fits) {
      dlpf = &d;
      break;
    }
  }
  if (dlpf == nullptr) {
    std::string options;
    for (const auto& d : chip_.dlpf)
      options += fmt::format("{}{:g}", options.empty() ? "" : ", ", d.gyro_bandwidth_hz);
    throw std::invalid_argument(fmt::format("{}: no low-pass bandwidth {:g} Hz (choose {})",
                                            chip_.name, c.dlpf_hz, options));
  }
  // Stop the FIFO while reconfiguring, so that no packet mixes two settings.
  bus_.write_u8(r::kUserCtrl, 0);
  bus_.write_u8(r::kFifoEn, 0);
  bus_.write_u8(r::kSmplrtDiv, static_cast<std::uint8_t>(n - 1));
  // ICM-20602 CONFIG bit 6 (FIFO_MODE): when full, keep the old samples and
  // flag the overflow rather than overwrite silently.
  bus_.write_u8(r::kConfig,
                static_cast<std::uint8_t>(dlpf->cfg | (chip_.has_accel_dlpf ? 0x40 : 0x00)));
  bus_.write_u8(r::kGyroConfig, static_cast<std::uint8_t>(gfs << 3));
  bus_.write_u8(r::kAccelConfig, static_cast<std::uint8_t>(afs << 3));
  if (chip_.has_accel_dlpf) bus_.write_u8(r::kAccelConfig2, dlpf->cfg);
  bus_.write_u8(r::kUserCtrl, r::kUserFifoReset);
  if (c.fifo) {
    bus_.write_u8(r::kFifoEn, chip_.fifo_enable_bits);
    bus_.write_u8(r::kUserCtrl, r::kUserFifoEn);
  }
  (void)bus_.read_u8(r::kIntStatus);  // clears a stale overflow flag
  // Read back: a bus that drops writes must not give silently wrong scaling.
  const std::uint8_t g = bus_.read_u8(r::kGyroConfig);
  const std::uint8_t a = bus_.read_u8(r::kAccelConfig);
  const std::uint8_t d = bus_.read_u8(r::kSmplrtDiv);
  if (((g >> 3) & 3) != gfs || ((a >> 3) & 3) != afs || d != n - 1)
    throw DeviceError(fmt::format(
        "{} on {}: configuration did not stick (GYRO_CONFIG 0x{:02x}, ACCEL_CONFIG 0x{:02x}, "
        "SMPLRT_DIV {})",
        chip_.name, bus_.describe(), g, a, d));
  config_ = c;
  gyro_fs_ = gfs;
  accel_fs_ = afs;
  dlpf_hz_ = dlpf->gyro_bandwidth_hz;
}

ImuSample InvenSenseImu::decode(const std::uint8_t* p) const {
  auto s16 = [&](int i) { return static_cast<std::int16_t>((p[i] << 8) | p[i + 1]); };
  ImuSample s;
  const double acc_scale = kStandardGravity / accel_lsb_per_g(accel_fs_);
  const double gyr_scale = math::kRadPerDeg / gyro_lsb_per_dps(gyro_fs_);
  for (int k = 0; k < 3; ++k) {
    s.acc[k] = s16(2 * k) * acc_scale;
    s.gyr[k] = s16(8 + 2 * k) * gyr_scale;
  }
  s.temperature_c = s16(6) / chip_.temp_lsb_per_c + chip_.temp_offset_c;
  return s;
}

ImuSample InvenSenseImu::read() {
  std::array<std::uint8_t, kPacketSize> b{};
  bus_.read(r::kAccelXoutH, b);
  return decode(b.data());
}

FifoRead InvenSenseImu::read_fifo() {
  if (!config_.fifo)
    throw std::logic_error(
        fmt::format("{}: read_fifo() without fifo in the configuration", chip_.name));
  FifoRead out;
  out.overflow = (bus_.read_u8(r::kIntStatus) & r::kIntFifoOverflow) != 0;
  std::array<std::uint8_t, 2> cnt{};
  bus_.read(r::kFifoCountH, cnt);
  const std::size_t count = (static_cast<std::size_t>(cnt[0] & 0x1F) << 8) | cnt[1];
  if (count > chip_.fifo_size)
    throw DeviceError(fmt::format("{} on {}: FIFO count {} exceeds the FIFO's {} bytes", chip_.name,
                                  bus_.describe(), count, chip_.fifo_size));
  const std::size_t packets = count / kPacketSize;
  std::vector<std::uint8_t> bytes(packets * kPacketSize);
  if (!bytes.empty()) bus_.read(r::kFifoRw, bytes);
  for (std::size_t i = 0; i < packets; ++i)
    out.samples.push_back(decode(bytes.data() + i * kPacketSize));
  if (out.overflow) {
    // Lost samples break the sample clock: start the FIFO again, aligned.
    bus_.write_u8(r::kUserCtrl, r::kUserFifoReset);
    bus_.write_u8(r::kUserCtrl, r::kUserFifoEn);
  }
  return out;
}

}  // namespace mimu::hub
