// Comparing a filter's BROAD figures with published per-trial figures (the
// reference files of shared/data/broad/reference, e.g. vqf.json), and
// leave-one-out cross-validation of a tuned filter: the figure on trials the
// parameters were not tuned on.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/tuner.hpp"

namespace mimu::eval {

/// Per-trial figures of another filter: trial name -> errors.
struct ReferenceFigures {
  std::string source;  // the file's "source" text, or its path
  std::map<std::string, BroadErrors> trials;
};

/// Reads a BROAD reference file ({"trials": {name: {total_rmse_deg,
/// heading_rmse_deg, inclination_rmse_deg}}}). Throws io::IoError naming the
/// file and the trial or field that is missing or not a number.
ReferenceFigures read_reference_figures(const std::string& path);

/// One trial against the reference: ours minus theirs (negative: better).
struct TrialComparison {
  std::string name;
  BroadErrors ours, theirs;
  bool win = false;  // lower total RMSE than the reference
};

struct Comparison {
  std::vector<TrialComparison> trials;  // in the order of `results`
  std::vector<std::string> missing;     // our trials the reference does not have
  BroadErrors ours_mean, theirs_mean;   // over the compared trials only
  int wins = 0;
};

/// Compares `results` with the reference, trial by trial.
Comparison compare_with_reference(const std::vector<TrialResult>& results,
                                  const ReferenceFigures& ref);

/// How to split the trials into folds for cross-validation.
enum class FoldBy { kTrial, kGroup };

struct CrossValidationOptions {
  FoldBy fold_by = FoldBy::kTrial;
  /// For kGroup: trial name -> fold name (e.g. BROAD's motion group).
  std::map<std::string, std::string> fold_of;
  TuneOptions tune;
};

struct Fold {
  std::string name;                 // the held-out trial or group
  std::vector<std::string> trials;  // held out in this fold
  nlohmann::json params;            // tuned on all other trials
  double tuned_on_objective = 0;    // mean total RMSE on the trials tuned on
};

struct CrossValidation {
  std::vector<TrialResult> held_out;  // each trial's figure from the fold that held it out
  std::vector<Fold> folds;
  BroadErrors mean;  // mean over trials of held_out (the reported figure)
};

/// Leave-one-out cross-validation: for each fold, tunes `tuned` on the other
/// trials from `base` and evaluates the fold's trials with the result.
CrossValidation cross_validate(const std::vector<io::Recording>& recs, const RunOptions& base,
                               const std::vector<TunedParameter>& tuned,
                               const CrossValidationOptions& opt,
                               const std::function<void(const std::string&)>& log = {});

}  // namespace mimu::eval
