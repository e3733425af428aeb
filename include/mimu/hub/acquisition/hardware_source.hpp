// A chain of hardware nodes as a NodeSource: each node is a sensor
// driver pair (MPU-9150 + AK8975, or ICM-20602 + MMC3416) on register buses.
// On Linux the buses are i2c-dev / spidev; in the tests and the simulated
// hub they are the simulated register maps (simulated_hardware_chain.hpp),
// so the samples have gone through the same register-level path as on hardware.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/hub/devices/invensense_imu.hpp"
#include "mimu/hub/devices/magnetometers.hpp"

namespace mimu::hub {

/// One node's sensors behind their drivers.
class NodeDevice {
 public:
  virtual ~NodeDevice() = default;
  virtual NodeInfo info() const = 0;
  /// Initialises (first call) or reconfigures the sensors for `rate_hz`.
  virtual void configure(double rate_hz) = 0;
  /// Reads this tick's sample into gyr, acc and (when a magnetometer
  /// measurement completed) mag/has_mag. Throws DeviceError on a bus fault.
  virtual void read(RawNodeSample& out) = 0;
  /// The highest magnetometer rate of the node's magnetometer.
  virtual double max_mag_rate_hz() const = 0;
};

/// MPU-9150 (I2C) with its AK8975 behind the bypass.
class Mpu9150Node : public NodeDevice {
 public:
  Mpu9150Node(NodeInfo info, RegisterBus& imu, RegisterBus& mag, ImuConfig base = {},
              Delay delay = sleeping_delay());
  NodeInfo info() const override { return info_; }
  void configure(double rate_hz) override;
  void read(RawNodeSample& out) override;
  double max_mag_rate_hz() const override;
  InvenSenseImu& imu() { return imu_; }
  Ak8975& magnetometer() { return mag_; }

 private:
  NodeInfo info_;
  ImuConfig base_;
  InvenSenseImu imu_;
  Ak8975 mag_;
  bool initialised_ = false;
  std::uint64_t reads_ = 0;
  std::uint64_t mag_every_ = 10;
};

/// ICM-20602 (SPI) with an MMC3416 (I2C).
class Icm20602Node : public NodeDevice {
 public:
  Icm20602Node(NodeInfo info, RegisterBus& imu, RegisterBus& mag, ImuConfig base = {},
               double mag_rate_hz = 500.0, Delay delay = sleeping_delay());
  NodeInfo info() const override { return info_; }
  void configure(double rate_hz) override;
  void read(RawNodeSample& out) override;
  double max_mag_rate_hz() const override { return mag_rate_hz_; }
  InvenSenseImu& imu() { return imu_; }
  Mmc3416& magnetometer() { return mag_; }

 private:
  NodeInfo info_;
  ImuConfig base_;
  double mag_rate_hz_;
  InvenSenseImu imu_;
  Mmc3416 mag_;
  bool initialised_ = false;
  std::uint64_t reads_ = 0;
  std::uint64_t mag_every_ = 2;
};

class HardwareChainSource : public NodeSource {
 public:
  using Clock = std::function<std::int64_t()>;  // hub monotonic time, ns
  /// Called at the start of every tick before the nodes are read: for the
  /// simulated chain it is the physics (it feeds the simulated chips).
  using BeforeTick = std::function<void(std::uint64_t tick, double rate_hz)>;

  /// Configures every device for `rate_hz`; DeviceError (naming the node and
  /// the bus) when a device does not answer as its datasheet says.
  HardwareChainSource(std::vector<std::unique_ptr<NodeDevice>> devices, double rate_hz,
                      BeforeTick before_tick = {}, Clock clock = {});

  std::vector<NodeInfo> nodes() const override;
  bool supports_rate(double hz) const override;
  void set_rate(double hz) override;
  double rate() const override { return rate_hz_; }
  /// A node whose read throws is reported kMissing for this tick (the error
  /// is kept in last_error()); the others are read as usual.
  bool read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) override;
  const std::string& last_error() const { return last_error_; }

 private:
  std::vector<std::unique_ptr<NodeDevice>> devices_;
  std::vector<std::uint16_t> counters_;
  std::vector<std::int64_t> device_time_ns_;
  double rate_hz_;
  BeforeTick before_tick_;
  Clock clock_;
  std::string last_error_;
};

}  // namespace mimu::hub
