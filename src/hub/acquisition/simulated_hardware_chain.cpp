#include "mimu/hub/acquisition/simulated_hardware_chain.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <stdexcept>

namespace mimu::hub {

std::unique_ptr<SimulatedHardwareChain> make_simulated_hardware_chain(const sim::Scenario& sc,
                                                                      const sim::SimOptions& opt,
                                                                      ImuConfig base) {
  auto chain = std::make_unique<SimulatedHardwareChain>();
  const bool improved = sc.sensor.name.find("ICM") != std::string::npos;
  std::vector<std::unique_ptr<NodeDevice>> devices;
  const Delay no_wait = [](std::chrono::microseconds) {};
  for (std::size_t i = 0; i < sc.nodes.size(); ++i) {
    chain->truth.push_back(sim::simulate_node(sc, i, opt));
    NodeInfo info{sc.nodes[i].name, improved ? "ICM-20602+MMC3416" : "MPU-9150",
                  fmt::format("SIM{:04d}", i)};
    if (improved) {
      chain->icm.push_back(std::make_unique<SimulatedIcm20602>());
      chain->mmc.push_back(std::make_unique<SimulatedMmc3416>());
      devices.push_back(std::make_unique<Icm20602Node>(info, *chain->icm.back(), *chain->mmc.back(),
                                                       base, opt.mag_rate_hz, no_wait));
    } else {
      chain->mpu.push_back(std::make_unique<SimulatedMpu9150>());
      devices.push_back(std::make_unique<Mpu9150Node>(
          info, *chain->mpu.back(), chain->mpu.back()->magnetometer_bus(), base, no_wait));
    }
  }
  SimulatedHardwareChain* c = chain.get();
  const double sim_rate = opt.rate_hz;
  auto feed = [c, improved, sim_rate](std::uint64_t tick, double rate_hz) {
    // The sample of the simulated session nearest the tick's time.
    const auto k =
        static_cast<std::size_t>(std::llround(static_cast<double>(tick) * sim_rate / rate_hz));
    for (std::size_t i = 0; i < c->truth.size(); ++i) {
      const sim::NodeOutput& o = c->truth[i];
      if (k >= o.gyr.size()) throw std::out_of_range("simulated session ended");
      // The magnetometer sees the true field with the node's errors: the
      // simulator's reading where it has one, else the last one.
      const Eigen::Vector3d& m = o.mag[k];
      if (improved) {
        c->icm[i]->sample(o.gyr[k], o.acc[k]);
        if (m.allFinite()) c->mmc[i]->set_field(m);
      } else {
        c->mpu[i]->sample(o.gyr[k], o.acc[k]);
        if (m.allFinite()) c->mpu[i]->magnetometer_bus().set_field(m);
      }
    }
  };
  // The magnetometers start their first measurement while being configured,
  // before the first tick: let them see the session's first field.
  for (std::size_t i = 0; i < chain->truth.size(); ++i) {
    for (const Eigen::Vector3d& m : chain->truth[i].mag) {
      if (!m.allFinite()) continue;
      if (improved) {
        chain->mmc[i]->set_field(m);
      } else {
        chain->mpu[i]->magnetometer_bus().set_field(m);
      }
      break;
    }
  }
  chain->source = std::make_unique<HardwareChainSource>(std::move(devices), opt.rate_hz, feed);
  return chain;
}

}  // namespace mimu::hub
