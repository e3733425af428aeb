#include "mimu/hub/acquisition/hardware_source.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "mimu/hub/devices/sensor_registers.hpp"

namespace mimu::hub {
namespace {

std::uint64_t every(double rate_hz, double max_hz) {
  return static_cast<std::uint64_t>(std::max(1.0, std::ceil(rate_hz / max_hz - 1e-9)));
}

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Gyro and accelerometer every sample; the magnetometer, a slower single-
// measurement device, every `mag_every` samples: read the finished
// measurement, start the next.
template <class Magnetometer>
void read_imu_and_mag(InvenSenseImu& imu, Magnetometer& mag, std::uint64_t& reads,
                      std::uint64_t mag_every, RawNodeSample& out) {
  const ImuSample s = imu.read();
  out.gyr = s.gyr;
  out.acc = s.acc;
  out.has_mag = false;
  if (++reads % mag_every == 0) {
    if (auto h = mag.read()) {
      out.mag = *h;
      out.has_mag = true;
    }
    mag.start();
  }
}

}  // namespace

// --- MPU-9150 node ------------------------------------------------------------

Mpu9150Node::Mpu9150Node(NodeInfo info, RegisterBus& imu, RegisterBus& mag, ImuConfig base,
                         Delay delay)
    : info_(std::move(info)),
      base_(base),
      imu_(imu, InvenSenseImu::mpu9150_chip(), delay),
      mag_(mag, delay) {}

double Mpu9150Node::max_mag_rate_hz() const {
  return reg::ak8975::kMaxRateHz;
}

void Mpu9150Node::configure(double rate_hz) {
  ImuConfig c = base_;
  c.rate_hz = rate_hz;
  if (!initialised_) {
    imu_.init(c);  // enables the bypass the AK8975 sits behind
    mag_.init();
    initialised_ = true;
  } else {
    imu_.configure(c);
  }
  mag_every_ = every(rate_hz, max_mag_rate_hz());
  reads_ = 0;
  mag_.start();
}

void Mpu9150Node::read(RawNodeSample& out) {
  read_imu_and_mag(imu_, mag_, reads_, mag_every_, out);
}

// --- ICM-20602 node -----------------------------------------------------------

Icm20602Node::Icm20602Node(NodeInfo info, RegisterBus& imu, RegisterBus& mag, ImuConfig base,
                           double mag_rate_hz, Delay delay)
    : info_(std::move(info)),
      base_(base),
      mag_rate_hz_(mag_rate_hz),
      imu_(imu, InvenSenseImu::icm20602_chip(true), delay),
      mag_(mag, delay) {}

void Icm20602Node::configure(double rate_hz) {
  ImuConfig c = base_;
  c.rate_hz = rate_hz;
  const double mag_rate = std::min(rate_hz, mag_rate_hz_);
  if (!initialised_) {
    imu_.init(c);
    mag_.init(mag_rate);
    initialised_ = true;
  } else {
    imu_.configure(c);
  }
  mag_every_ = every(rate_hz, mag_rate);
  reads_ = 0;
  mag_.start();
}

void Icm20602Node::read(RawNodeSample& out) {
  read_imu_and_mag(imu_, mag_, reads_, mag_every_, out);
}

// --- The chain ----------------------------------------------------------------

HardwareChainSource::HardwareChainSource(std::vector<std::unique_ptr<NodeDevice>> devices,
                                         double rate_hz, BeforeTick before_tick, Clock clock)
    : devices_(std::move(devices)),
      counters_(devices_.size(), 0),
      device_time_ns_(devices_.size(), 0),
      rate_hz_(rate_hz),
      before_tick_(std::move(before_tick)),
      clock_(clock ? std::move(clock) : Clock(steady_ns)) {
  for (std::size_t i = 0; i < devices_.size(); ++i) {
    try {
      devices_[i]->configure(rate_hz);
    } catch (const std::exception& e) {
      throw DeviceError(fmt::format("node {} '{}': {}", i, devices_[i]->info().name, e.what()));
    }
  }
}

std::vector<NodeInfo> HardwareChainSource::nodes() const {
  std::vector<NodeInfo> out;
  for (const auto& d : devices_) out.push_back(d->info());
  return out;
}

bool HardwareChainSource::supports_rate(double hz) const {
  // The InvenSense parts: 1000 / n Hz; the hub's presets are all of that form.
  for (const double r : {100.0, 200.0, 500.0, 1000.0})
    if (hz == r) return true;
  return false;
}

void HardwareChainSource::set_rate(double hz) {
  if (!supports_rate(hz))
    throw std::invalid_argument(
        fmt::format("hardware chain: {} Hz is not one of 100, 200, 500, 1000", hz));
  for (auto& d : devices_) d->configure(hz);
  rate_hz_ = hz;
}

bool HardwareChainSource::read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) {
  if (before_tick_) {
    try {
      before_tick_(tick, rate_hz_);
    } catch (const std::out_of_range&) {
      return false;  // the simulated session has ended
    }
  }
  out.resize(devices_.size());
  const auto period_ns = static_cast<std::int64_t>(std::llround(1e9 / rate_hz_));
  for (std::size_t i = 0; i < devices_.size(); ++i) {
    RawNodeSample& s = out[i];
    s = RawNodeSample{};
    try {
      devices_[i]->read(s);
      s.status = NodeStatus::kOk;
    } catch (const std::exception& e) {
      s.status = NodeStatus::kMissing;
      last_error_ = fmt::format("node {} '{}': {}", i, devices_[i]->info().name, e.what());
    }
    // The node's own sample counter and clock advance with every sample it
    // takes, read or not.
    s.counter = counters_[i]++;
    s.device_time_ns = device_time_ns_[i];
    device_time_ns_[i] += period_ns;
    s.receive_time_ns = clock_();
  }
  return true;
}

}  // namespace mimu::hub
