// Running a filter over a set of trials and summarising BROAD's figures.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "mimu/eval/metrics.hpp"
#include "mimu/eval/offline.hpp"
#include "mimu/io/recording.hpp"

namespace mimu::eval {

/// Files named directly, and every *.hdf5/*.h5/*.csv in named folders (sorted).
/// Throws io::IoError for a path that does not exist or a folder with none.
std::vector<std::string> expand_inputs(const std::vector<std::string>& inputs);

/// Trial name: the file name without folder and extension.
std::string trial_name(const std::string& path);

struct TrialResult {
  std::string name;
  BroadErrors errors;
};

/// Runs `opt` on every recording (on `threads` threads), in input order.
/// `progress(done, total)` is called after each trial when given.
std::vector<TrialResult> evaluate_trials(
    const std::vector<io::Recording>& recs, const RunOptions& opt, int threads = 2,
    const std::function<void(std::size_t, std::size_t)>& progress = {});

/// Mean of the trials' RMS values (BROAD's group figure).
BroadErrors mean_errors(const std::vector<TrialResult>& results);

/// BROAD's trial groups from trials.json (trial name -> group names); empty
/// when the file does not exist. Throws io::IoError for a malformed file.
std::map<std::string, std::vector<std::string>> read_trial_groups(const std::string& trials_json);

/// The fixed split of the 17 shared BROAD trials into a tuning part and a
/// held-out part (README "Accuracy"): one of each kind on each side where the
/// kind has two or more trials.
const std::vector<std::string>& broad_tuning_trials();
const std::vector<std::string>& broad_holdout_trials();

}  // namespace mimu::eval
