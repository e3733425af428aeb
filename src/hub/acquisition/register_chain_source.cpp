#include "mimu/hub/acquisition/register_chain_source.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "mimu/sim/scenario.hpp"

namespace mimu::hub {

RegisterChainSource::RegisterChainSource(const SimChainOptions& opt) {
  sim::ScenarioConfig c = sim::default_config(opt.scenario);
  if (c.scenario != "walking" && c.scenario != "running")
    throw std::invalid_argument("register chain: scenario '" + opt.scenario +
                                "' is not a lower-body one (walking, running)");
  if (opt.nodes < 1 || opt.nodes > sim::kSegmentCount)
    throw std::invalid_argument("register chain: 1 to " + std::to_string(sim::kSegmentCount) +
                                " nodes (one per simulated segment)");
  c.nodes = opt.nodes;
  c.duration_s = opt.loop_s;
  c.rate_hz = opt.rate_hz;
  c.seed = opt.seed;
  chain_ = make_simulated_hardware_chain(sim::build_scenario(c), sim::sim_options(c));
}

std::vector<sensor::NodeCalibration> RegisterChainSource::calibrations() const {
  std::vector<sensor::NodeCalibration> cals;
  for (const auto& t : chain_->truth) cals.push_back(t.calibration);
  return cals;
}

}  // namespace mimu::hub
