#include "mimu/exp/experiments.hpp"

#include <fmt/format.h>

#include <stdexcept>

namespace mimu::exp {

const std::vector<std::string>& experiment_names() {
  static const std::vector<std::string> names = {"rate", "optical", "acceleration", "magnetic",
                                                 "table2"};
  return names;
}

ExperimentResult run_experiment(const std::string& name, const ExperimentOptions& opt) {
  if (name == "rate") return run_rate(opt);
  if (name == "optical") return run_optical(opt);
  if (name == "acceleration") return run_acceleration(opt);
  if (name == "magnetic") return run_magnetic(opt);
  if (name == "table2") return run_table2(opt);
  throw std::invalid_argument(fmt::format("unknown experiment '{}' (known: {}, all)", name,
                                          fmt::join(experiment_names(), ", ")));
}

}  // namespace mimu::exp
