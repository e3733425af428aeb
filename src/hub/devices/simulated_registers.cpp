#include "mimu/hub/devices/simulated_registers.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mimu/hub/devices/invensense_imu.hpp"
#include "mimu/hub/devices/sensor_registers.hpp"
#include "mimu/math/units.hpp"

namespace mimu::hub {
namespace r = reg::invensense;

namespace {

std::int16_t saturate16(double v) {
  return static_cast<std::int16_t>(std::clamp(std::lround(v), -32768L, 32767L));
}

}  // namespace

// --- InvenSense ---------------------------------------------------------------

SimulatedInvenSense::SimulatedInvenSense(std::string describe, std::uint8_t who_am_i,
                                         std::uint8_t pwr_reset, double temp_lsb_per_c,
                                         double temp_offset_c, std::size_t fifo_size,
                                         bool fifo_always_temp)
    : describe_(std::move(describe)),
      who_am_i_(who_am_i),
      pwr_reset_(pwr_reset),
      temp_lsb_(temp_lsb_per_c),
      temp_offset_(temp_offset_c),
      fifo_size_(fifo_size),
      fifo_always_temp_(fifo_always_temp) {
  reset();
}

void SimulatedInvenSense::reset() {
  regs_.fill(0);
  regs_[r::kPwrMgmt1] = pwr_reset_;
  regs_[r::kWhoAmI] = who_am_i_;
  fifo_.clear();
}

bool SimulatedInvenSense::asleep() const {
  return (regs_[r::kPwrMgmt1] & r::kSleep) != 0;
}

void SimulatedInvenSense::write_register(std::uint8_t reg, std::uint8_t v) {
  switch (reg) {
    case r::kPwrMgmt1:
      if (v & r::kDeviceReset) {
        reset();  // the bit clears itself once the reset is done
      } else {
        regs_[reg] = v;
      }
      return;
    case r::kUserCtrl:
      if (v & r::kUserFifoReset) fifo_.clear();
      regs_[reg] = static_cast<std::uint8_t>(v & ~r::kUserFifoReset);
      return;
    case r::kWhoAmI:
    case r::kIntStatus:
    case r::kFifoCountH:
    case r::kFifoCountL:
    case r::kFifoRw:
      return;  // read-only (FIFO writes by the host are not used)
    default:
      if (reg >= r::kAccelXoutH && reg < r::kGyroXoutH + 6) return;  // sensor data: read-only
      regs_[reg] = v;
  }
}

void SimulatedInvenSense::write(std::uint8_t reg, std::span<const std::uint8_t> data) {
  if (ignore_writes_) return;
  for (std::size_t i = 0; i < data.size(); ++i)
    write_register(static_cast<std::uint8_t>((reg + i) & 0x7F), data[i]);
}

void SimulatedInvenSense::read(std::uint8_t reg, std::span<std::uint8_t> out) {
  reg &= 0x7F;
  if (reg == r::kFifoRw) {
    // Burst reads of FIFO_R_W pop successive FIFO bytes (the address does
    // not advance); an empty FIFO reads as 0xFF.
    for (auto& b : out) {
      if (fifo_.empty()) {
        b = 0xFF;
      } else {
        b = fifo_.front();
        fifo_.pop_front();
      }
    }
    return;
  }
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto a = static_cast<std::uint8_t>((reg + i) & 0x7F);
    if (a == r::kFifoCountH) {
      out[i] = static_cast<std::uint8_t>((fifo_.size() >> 8) & 0x1F);
    } else if (a == r::kFifoCountL) {
      out[i] = static_cast<std::uint8_t>(fifo_.size() & 0xFF);
    } else {
      out[i] = regs_[a];
      if (a == r::kIntStatus) regs_[a] = 0;  // INT_STATUS clears on read
    }
  }
}

void SimulatedInvenSense::sample(const math::Vec3<double>& gyr, const math::Vec3<double>& acc,
                                 double temperature_c) {
  if (asleep()) return;
  const int gfs = (regs_[r::kGyroConfig] >> 3) & 3;
  const int afs = (regs_[r::kAccelConfig] >> 3) & 3;
  const double g_lsb = gyro_lsb_per_dps(gfs) * math::kDegPerRad;  // per rad/s
  const double a_lsb = accel_lsb_per_g(afs) / kStandardGravity;   // per m/s^2
  std::array<std::uint8_t, 14> p{};
  auto put = [&](int at, std::int16_t v) {
    p[static_cast<std::size_t>(at)] = static_cast<std::uint8_t>((v >> 8) & 0xFF);
    p[static_cast<std::size_t>(at + 1)] = static_cast<std::uint8_t>(v & 0xFF);
  };
  for (int k = 0; k < 3; ++k) {
    put(2 * k, saturate16(acc[k] * a_lsb));
    put(8 + 2 * k, saturate16(gyr[k] * g_lsb));
  }
  put(6, saturate16((temperature_c - temp_offset_) * temp_lsb_));
  std::copy(p.begin(), p.end(), regs_.begin() + r::kAccelXoutH);
  regs_[r::kIntStatus] |= r::kIntDataReady;
  if (regs_[r::kUserCtrl] & r::kUserFifoEn) push_fifo(p);
}

void SimulatedInvenSense::push_fifo(const std::array<std::uint8_t, 14>& p) {
  const std::uint8_t en = regs_[r::kFifoEn];
  // Bytes in register order: accel, temperature, gyro x, y, z, each only
  // when its FIFO_EN bit is set (ICM-20602: the temperature comes with
  // either sensor; its FIFO_EN has one bit for all gyro axes, 0x10).
  std::array<std::uint8_t, 14> b{};
  std::size_t n = 0;
  auto take = [&](int from, int count) {
    for (int i = 0; i < count; ++i) b[n++] = p[static_cast<std::size_t>(from + i)];
  };
  const bool accel = (en & 0x08) != 0;
  bool gx, gy, gz, temp;
  if (fifo_always_temp_) {
    gx = gy = gz = (en & 0x10) != 0;
    temp = accel || gx;
  } else {
    gx = (en & 0x40) != 0;
    gy = (en & 0x20) != 0;
    gz = (en & 0x10) != 0;
    temp = (en & 0x80) != 0;
  }
  if (accel) take(0, 6);
  if (temp) take(6, 2);
  if (gx) take(8, 2);
  if (gy) take(10, 2);
  if (gz) take(12, 2);
  if (n == 0) return;
  if (fifo_.size() + n > fifo_size_) {
    regs_[r::kIntStatus] |= r::kIntFifoOverflow;  // FIFO_MODE = 1: new data dropped
    return;
  }
  fifo_.insert(fifo_.end(), b.begin(), b.begin() + static_cast<std::ptrdiff_t>(n));
}

// --- AK8975 -------------------------------------------------------------------

SimulatedAk8975::SimulatedAk8975(std::string describe, std::array<std::uint8_t, 3> asa)
    : describe_(std::move(describe)), asa_(asa) {
  regs_[reg::ak8975::kWia] = reg::ak8975::kWiaValue;
  regs_[0x01] = 0x9A;  // INFO: device information, AKM internal
}

void SimulatedAk8975::write(std::uint8_t reg, std::span<const std::uint8_t> data) {
  if (!reachable_)
    throw DeviceError(
        fmt::format("{}: no acknowledge (is the MPU-9150's I2C bypass enabled?)", describe_));
  for (std::size_t i = 0; i < data.size(); ++i) {
    const auto a = static_cast<std::size_t>(reg + i);
    if (a != reg::ak8975::kCntl) continue;  // CNTL is the only register the drivers write
    regs_[a] = data[i] & 0x0F;
    if (regs_[a] == reg::ak8975::kModeSingle) measure();
  }
}

void SimulatedAk8975::measure() {
  namespace ak = reg::ak8975;
  ++measurements_;
  bool overflow = false;
  for (int i = 0; i < 3; ++i) {
    const double adj =
        (static_cast<double>(asa_[static_cast<std::size_t>(i)]) - 128.0) * 0.5 / 128.0 + 1.0;
    long c = std::lround(field_[i] / (ak::kMicroteslaPerLsb * adj));
    if (c > 4095 || c < -4096) overflow = true;
    c = std::clamp(c, -4096L, 4095L);
    const auto v = static_cast<std::uint16_t>(static_cast<std::int16_t>(c));
    regs_[static_cast<std::size_t>(ak::kHxl + 2 * i)] = static_cast<std::uint8_t>(v & 0xFF);
    regs_[static_cast<std::size_t>(ak::kHxl + 2 * i + 1)] = static_cast<std::uint8_t>(v >> 8);
  }
  regs_[ak::kSt1] = ak::kDrdy;
  regs_[ak::kSt2] = overflow ? ak::kHofl : 0;
  // After a single measurement the chip returns to power-down by itself.
  regs_[ak::kCntl] = ak::kModePowerDown;
}

void SimulatedAk8975::read(std::uint8_t reg, std::span<std::uint8_t> out) {
  namespace ak = reg::ak8975;
  if (!reachable_)
    throw DeviceError(
        fmt::format("{}: no acknowledge (is the MPU-9150's I2C bypass enabled?)", describe_));
  const bool fuse = regs_[ak::kCntl] == ak::kModeFuseRom;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto a = static_cast<std::size_t>(reg + i);
    if (a >= ak::kAsax && a < ak::kAsax + 3u) {
      out[i] = fuse ? asa_[a - ak::kAsax] : 0;  // the fuse ROM reads only in fuse-access mode
    } else {
      out[i] = a < regs_.size() ? regs_[a] : 0;
    }
    if (a == ak::kSt2) regs_[ak::kSt1] = 0;  // reading ST2 releases the data
  }
}

SimulatedMpu9150::SimulatedMpu9150(std::array<std::uint8_t, 3> asa)
    : SimulatedInvenSense("simulated MPU-9150 at I2C 0x68", reg::mpu9150::kWhoAmIValue,
                          reg::mpu9150::kPwrMgmt1Reset, 340.0, 35.0, reg::mpu9150::kFifoSize,
                          false),
      ak_("simulated AK8975 at I2C 0x0C", asa) {}

void SimulatedMpu9150::write_register(std::uint8_t reg, std::uint8_t value) {
  SimulatedInvenSense::write_register(reg, value);
  ak_.set_reachable((regs_[r::kIntPinCfg] & r::kBypassEn) != 0);
}

SimulatedIcm20602::SimulatedIcm20602()
    : SimulatedInvenSense("simulated ICM-20602 on SPI", reg::icm20602::kWhoAmIValue,
                          reg::icm20602::kPwrMgmt1Reset, 326.8, 25.0, reg::icm20602::kFifoSize,
                          true) {}

// --- MMC3416 ------------------------------------------------------------------

SimulatedMmc3416::SimulatedMmc3416(const math::Vec3<double>& offset_ut) : offset_(offset_ut) {
  reset();
}

void SimulatedMmc3416::reset() {
  regs_.fill(0);
  regs_[reg::mmc3416::kProductId] = reg::mmc3416::kProductIdValue;
}

void SimulatedMmc3416::write(std::uint8_t reg, std::span<const std::uint8_t> data) {
  namespace mmc = reg::mmc3416;
  for (std::size_t i = 0; i < data.size(); ++i) {
    const auto a = static_cast<std::size_t>(reg + i);
    const std::uint8_t v = data[i];
    if (a == mmc::kCtrl1) {
      if (v & mmc::kSwReset) {
        const std::uint8_t id = regs_[mmc::kProductId];
        reset();
        regs_[mmc::kProductId] = id;
      } else {
        regs_[a] = v;
      }
    } else if (a == mmc::kCtrl0) {
      if (v & mmc::kSet) polarity_ = 1.0;
      if (v & mmc::kReset) polarity_ = -1.0;
      regs_[mmc::kStatus] = 0;
      if (v & mmc::kTm) measure();
      regs_[a] = static_cast<std::uint8_t>(v & ~(mmc::kTm | mmc::kSet | mmc::kReset));
    }
  }
}

void SimulatedMmc3416::measure() {
  namespace mmc = reg::mmc3416;
  const mmc::Mode& m = mmc::kModes[regs_[mmc::kCtrl1] & 3];
  const long zero = 1L << (m.bits - 1);
  const long top = (1L << m.bits) - 1;
  for (int i = 0; i < 3; ++i) {
    // The bridge sees the field with the sign of the last SET/RESET pulse,
    // plus its offset (which does not flip).
    const double gauss = (polarity_ * field_[i] + offset_[i]) / 100.0;
    const long c = std::clamp(zero + std::lround(gauss * m.counts_per_gauss), 0L, top);
    regs_[static_cast<std::size_t>(2 * i)] = static_cast<std::uint8_t>(c & 0xFF);
    regs_[static_cast<std::size_t>(2 * i + 1)] = static_cast<std::uint8_t>((c >> 8) & 0xFF);
  }
  regs_[mmc::kStatus] = mmc::kMeasDone;
}

void SimulatedMmc3416::read(std::uint8_t reg, std::span<std::uint8_t> out) {
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto a = static_cast<std::size_t>(reg + i);
    out[i] = a < regs_.size() ? regs_[a] : 0;
  }
}

}  // namespace mimu::hub
