// Driver for the InvenSense 6-axis cores the nodes use (MPU-9150's MPU-6050
// part over I2C, ICM-20602 over SPI): reset, identity check, rate, full
// scale, digital low-pass filter and FIFO configuration, and reading scaled
// to SI units. The chips differ in a few registers and constants (Chip).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "mimu/hub/devices/register_bus.hpp"
#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::hub {

/// Waits; the Linux back ends sleep, simulated tests pass a no-op.
using Delay = std::function<void(std::chrono::microseconds)>;
Delay sleeping_delay();

struct ImuConfig {
  double rate_hz = 1000.0;    // output data rate: 1000 / n Hz for n = 1..256
  int gyro_range_dps = 2000;  // 250, 500, 1000, 2000
  int accel_range_g = 16;     // 2, 4, 8, 16
  double dlpf_hz = 0.0;       // gyro low-pass bandwidth; 0: the widest below rate / 2
  bool fifo = false;          // samples go through the FIFO (read_fifo) instead of read()
};

struct ImuSample {
  math::Vec3<double> gyr = math::Vec3<double>::Zero();  // rad/s
  math::Vec3<double> acc = math::Vec3<double>::Zero();  // m/s^2
  double temperature_c = 0.0;
};

struct FifoRead {
  std::vector<ImuSample> samples;  // oldest first
  bool overflow = false;           // the FIFO filled up and samples were lost; it has been reset
};

/// Full-scale codes (FS_SEL / AFS_SEL), for the daisy-chain raw frame too.
int gyro_fs_code(int range_dps);  // throws std::invalid_argument
int accel_fs_code(int range_g);
double gyro_lsb_per_dps(int code);  // 131, 65.5, 32.8, 16.4
double accel_lsb_per_g(int code);   // 16384, 8192, 4096, 2048
using math::kStandardGravity;       // the datasheets' g

class InvenSenseImu {
 public:
  /// One digital low-pass setting at the 1 kHz internal rate.
  struct DlpfSetting {
    std::uint8_t cfg;
    double gyro_bandwidth_hz;
  };
  struct Chip {
    std::string name;  // "MPU-9150"
    std::uint8_t who_am_i = 0;
    double temp_lsb_per_c = 340.0, temp_offset_c = 35.0;  // T = raw / lsb + offset
    std::vector<DlpfSetting> dlpf;                        // widest first
    std::uint8_t fifo_enable_bits = 0;  // FIFO_EN value for accel + temperature + gyro
    std::size_t fifo_size = 1024;
    bool has_accel_dlpf = false;  // ICM-20602: ACCEL_CONFIG2
    bool disable_i2c = false;     // ICM-20602 on SPI: I2C_IF_DIS
    bool enable_bypass = false;   // MPU-9150: the AK8975 on the host's I2C
  };
  static Chip mpu9150_chip();
  static Chip icm20602_chip(bool on_spi = true);

  InvenSenseImu(RegisterBus& bus, Chip chip, Delay delay = sleeping_delay());

  /// Checks WHO_AM_I, resets, wakes, configures. DeviceError names the chip,
  /// the bus and the value read.
  void init(const ImuConfig& config);
  /// Changes rate, ranges, filter and FIFO (resets the FIFO).
  void configure(const ImuConfig& config);
  /// The latest sample from the data registers.
  ImuSample read();
  /// Every complete sample in the FIFO.
  FifoRead read_fifo();

  const ImuConfig& config() const { return config_; }
  int gyro_fs() const { return gyro_fs_; }
  int accel_fs() const { return accel_fs_; }
  double dlpf_bandwidth_hz() const { return dlpf_hz_; }
  const Chip& chip() const { return chip_; }
  RegisterBus& bus() { return bus_; }
  static constexpr std::size_t kPacketSize = 14;  // accel(6) temp(2) gyro(6), big-endian

 private:
  void check_identity(const char* when);
  ImuSample decode(const std::uint8_t* p) const;

  RegisterBus& bus_;
  Chip chip_;
  Delay delay_;
  ImuConfig config_;
  int gyro_fs_ = 3, accel_fs_ = 3;
  double dlpf_hz_ = 0.0;
};

}  // namespace mimu::hub
