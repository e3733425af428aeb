// The simulated chain on simulated register maps: the simulator's readings
// written into datasheet register maps every tick and read back through the
// real drivers (HardwareChainSource), the hardware path without hardware.
#pragma once

#include <memory>
#include <vector>

#include "mimu/hub/acquisition/hardware_source.hpp"
#include "mimu/hub/devices/simulated_registers.hpp"
#include "mimu/sim/simulator.hpp"

namespace mimu::hub {

/// A simulated chain on simulated register maps: node i of the scenario,
/// simulated at `opt.rate_hz`, feeds a SimulatedIcm20602 + SimulatedMmc3416
/// (sensor preset "icm20602") or a SimulatedMpu9150 (otherwise) every tick;
/// the drivers read them back. The simulated session's values are what the
/// chips "measure", so the source's output equals them to the chips'
/// quantisation. Ends when the simulated session does.
struct SimulatedHardwareChain {
  std::vector<sim::NodeOutput> truth;
  std::vector<std::unique_ptr<SimulatedIcm20602>> icm;
  std::vector<std::unique_ptr<SimulatedMmc3416>> mmc;
  std::vector<std::unique_ptr<SimulatedMpu9150>> mpu;
  std::unique_ptr<HardwareChainSource> source;
};
std::unique_ptr<SimulatedHardwareChain> make_simulated_hardware_chain(const sim::Scenario& sc,
                                                                      const sim::SimOptions& opt,
                                                                      ImuConfig base = {});

}  // namespace mimu::hub
