// Simulated sensor chips: register maps that behave as the datasheets
// describe (reset values, WHO_AM_I, full-scale and filter registers, data
// registers in the chip's byte order, FIFO with count, overflow and reset,
// the AK8975's single-measurement mode and fuse ROM, the MMC3416's
// measurement, SET/RESET and resolution modes), fed with physical values by
// the simulator. The drivers cannot tell them from the real chips, so the
// whole driver path runs in the tests.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <string>

#include "mimu/hub/devices/register_bus.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::hub {

/// The shared InvenSense register file (MPU-9150 and ICM-20602).
class SimulatedInvenSense : public RegisterBus {
 public:
  std::string describe() const override { return describe_; }
  void write(std::uint8_t reg, std::span<const std::uint8_t> data) override;
  void read(std::uint8_t reg, std::span<std::uint8_t> out) override;

  /// The chip takes one sample: rates in rad/s, specific force in m/s^2.
  /// Quantised at the configured full scale, saturated to int16; into the
  /// data registers and, when enabled, the FIFO. Ignored while asleep.
  void sample(const math::Vec3<double>& gyr, const math::Vec3<double>& acc,
              double temperature_c = 25.0);

  std::uint8_t reg(std::uint8_t r) const { return regs_[r & 0x7F]; }
  std::size_t fifo_bytes() const { return fifo_.size(); }
  bool asleep() const;
  /// Makes WHO_AM_I answer `id` (a wrong or counterfeit chip).
  void set_who_am_i(std::uint8_t id) {
    who_am_i_ = id;
    regs_[0x75] = id;
  }
  /// Drops every register write from now on (a bus that NAKs silently).
  void set_ignore_writes(bool ignore) { ignore_writes_ = ignore; }

 protected:
  SimulatedInvenSense(std::string describe, std::uint8_t who_am_i, std::uint8_t pwr_reset,
                      double temp_lsb_per_c, double temp_offset_c, std::size_t fifo_size,
                      bool fifo_always_temp);
  virtual void write_register(std::uint8_t reg, std::uint8_t value);
  void reset();

  std::array<std::uint8_t, 128> regs_{};

 private:
  void push_fifo(const std::array<std::uint8_t, 14>& packet);

  std::string describe_;
  std::uint8_t who_am_i_, pwr_reset_;
  double temp_lsb_, temp_offset_;
  std::size_t fifo_size_;
  bool fifo_always_temp_;  // ICM-20602: temperature comes with accel or gyro
  bool ignore_writes_ = false;
  std::deque<std::uint8_t> fifo_;
};

/// AK8975 register map (behind the MPU-9150's bypass).
class SimulatedAk8975 : public RegisterBus {
 public:
  SimulatedAk8975(std::string describe, std::array<std::uint8_t, 3> asa);
  std::string describe() const override { return describe_; }
  void write(std::uint8_t reg, std::span<const std::uint8_t> data) override;
  void read(std::uint8_t reg, std::span<std::uint8_t> out) override;
  /// The field the next measurement sees, uT.
  void set_field(const math::Vec3<double>& ut) { field_ = ut; }
  void set_reachable(bool r) { reachable_ = r; }
  void set_wia(std::uint8_t v) { regs_[0] = v; }
  std::uint8_t mode() const { return regs_[0x0A]; }
  std::uint32_t measurements() const { return measurements_; }

 private:
  void measure();
  std::string describe_;
  std::array<std::uint8_t, 3> asa_;
  std::array<std::uint8_t, 0x13> regs_{};
  math::Vec3<double> field_ = math::Vec3<double>::Zero();
  bool reachable_ = false;
  std::uint32_t measurements_ = 0;
};

class SimulatedMpu9150 : public SimulatedInvenSense {
 public:
  /// `asa`: the AK8975's fuse-ROM sensitivity adjustment values.
  explicit SimulatedMpu9150(std::array<std::uint8_t, 3> asa = {0xA8, 0xB1, 0x9C});
  /// The AK8975 at I2C address 0x0C: answers only while the MPU's
  /// I2C_BYPASS_EN is set, like the real part.
  SimulatedAk8975& magnetometer_bus() { return ak_; }

 protected:
  void write_register(std::uint8_t reg, std::uint8_t value) override;

 private:
  SimulatedAk8975 ak_;
};

class SimulatedIcm20602 : public SimulatedInvenSense {
 public:
  SimulatedIcm20602();
};

class SimulatedMmc3416 : public RegisterBus {
 public:
  /// `offset_ut`: the bridge offset that SET/RESET lets the driver remove.
  explicit SimulatedMmc3416(const math::Vec3<double>& offset_ut = math::Vec3<double>(3.0, -2.0,
                                                                                     1.5));
  std::string describe() const override { return "simulated MMC3416 at I2C 0x30"; }
  void write(std::uint8_t reg, std::span<const std::uint8_t> data) override;
  void read(std::uint8_t reg, std::span<std::uint8_t> out) override;
  void set_field(const math::Vec3<double>& ut) { field_ = ut; }
  void set_product_id(std::uint8_t v) { regs_[0x20] = v; }
  int mode() const { return regs_[0x08] & 3; }
  bool set_polarity() const { return polarity_ > 0; }

 private:
  void reset();
  void measure();
  std::array<std::uint8_t, 0x21> regs_{};
  math::Vec3<double> field_ = math::Vec3<double>::Zero();
  math::Vec3<double> offset_;
  double polarity_ = 1.0;  // +1 after SET, -1 after RESET
};

}  // namespace mimu::hub
