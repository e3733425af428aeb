// The hub's hardware path without hardware: the simulated lower-body chain
// read through the real drivers (MPU-9150/AK8975 or ICM-20602/MMC3416,
// hardware_source.hpp) from simulated datasheet register maps. `mimu hub
// --source registers` runs it, so the drivers, FIFO reads, scaling and
// quantisation are exercised end to end by the same pipeline a real chain
// would feed. The session plays once and then ends.
#pragma once

#include <memory>
#include <vector>

#include "mimu/hub/acquisition/sim_chain_source.hpp"
#include "mimu/hub/acquisition/simulated_hardware_chain.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::hub {

class RegisterChainSource : public NodeSource {
 public:
  /// `opt.loop_s` is the session length here; the scenario and node count as
  /// for the simulated chain. Throws std::invalid_argument for bad options.
  explicit RegisterChainSource(const SimChainOptions& opt);
  std::vector<NodeInfo> nodes() const override { return chain_->source->nodes(); }
  bool supports_rate(double hz) const override { return chain_->source->supports_rate(hz); }
  void set_rate(double hz) override { chain_->source->set_rate(hz); }
  double rate() const override { return chain_->source->rate(); }
  bool read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) override {
    return chain_->source->read_tick(tick, out);
  }
  /// Each node's calibration record (the simulator's, Eq. 4-6).
  std::vector<sensor::NodeCalibration> calibrations() const;

 private:
  std::unique_ptr<SimulatedHardwareChain> chain_;  // the chips live as long as the source
};

}  // namespace mimu::hub
