// The paper's experiments (section 5, Figures 7-14, Table 2) reproduced on
// simulated sessions: `mimu experiment rate|optical|acceleration|magnetic|
// table2|all -o DIR`. Each experiment simulates its scenario with the sim
// layer, runs the filters over it and writes DIR/<name>/report.md,
// DIR/<name>/figures.json and PNG plots like the paper's figures
// (docs/experiments.md lists them).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace mimu::exp {

struct ExperimentOptions {
  std::string out_dir;  // DIR; empty: compute the figures, write nothing
  std::uint64_t seed = 1;
  /// Simulated duration; 0: the experiment's own (60-600 s). The tests use
  /// shorter sessions.
  double duration_s = 0;
  bool plots = true;  // PNGs need gnuplot; the numbers do not
};

struct ExperimentResult {
  std::string name;
  nlohmann::ordered_json figures;  // what figures.json holds
  std::vector<std::string> files;  // everything written
  double seconds = 0;              // wall time of the experiment
};

/// rate, optical, acceleration, magnetic, table2 (the order of `all`).
const std::vector<std::string>& experiment_names();

/// Runs one experiment; std::invalid_argument for an unknown name.
ExperimentResult run_experiment(const std::string& name, const ExperimentOptions& opt);

ExperimentResult run_rate(const ExperimentOptions& opt);
ExperimentResult run_optical(const ExperimentOptions& opt);
ExperimentResult run_acceleration(const ExperimentOptions& opt);
ExperimentResult run_magnetic(const ExperimentOptions& opt);
ExperimentResult run_table2(const ExperimentOptions& opt);

}  // namespace mimu::exp
