// Deterministic parameter search for the filters' defaults (`mimu tune`).
//
// Pattern search (coordinate descent with shrinking steps) in log space on
// the mean total RMSE over a set of trials: derivative-free, reproducible to
// the bit for the same inputs, and robust to the noisy, non-smooth objective
// an RMSE over real data is.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "mimu/eval/benchmark.hpp"

namespace mimu::eval {

/// One tuned parameter: a JSON pointer into the filter's params, its range.
struct TunedParameter {
  std::string pointer;  // e.g. "/ra/variance"
  double lower = 0;
  double upper = 0;
  bool log_scale = true;
};

/// The parameters `mimu tune` searches for a filter by default.
std::vector<TunedParameter> default_tuned_parameters(const std::string& filter);

struct TuneOptions {
  int max_sweeps = 12;        // passes over all parameters
  double initial_step = 2.0;  // multiplicative (log scale) or fraction of range
  double min_step = 1.08;     // stop when the step has shrunk below this
  int threads = 2;
};

struct TuneResult {
  nlohmann::json params;       // the best full parameter set
  double objective = 0;        // mean total RMSE (deg) on the tuning trials
  double start_objective = 0;  // at the starting point
  int evaluations = 0;
};

/// Minimises the mean total RMSE of `base` over `recs` by varying `tuned`.
/// `log(line)` receives one progress line per improvement.
TuneResult tune_filter(const std::vector<io::Recording>& recs, const RunOptions& base,
                       const std::vector<TunedParameter>& tuned, const TuneOptions& opt,
                       const std::function<void(const std::string&)>& log = {});

}  // namespace mimu::eval
