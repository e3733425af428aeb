#include "mimu/eval/compare.hpp"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "mimu/io/file_format.hpp"

namespace mimu::eval {

using nlohmann::json;

ReferenceFigures read_reference_figures(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw io::IoError(fmt::format("{}: cannot open reference figures", path));
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw io::IoError(fmt::format("{}: not JSON ({})", path, e.what()));
  }
  if (!j.is_object() || !j.contains("trials") || !j.at("trials").is_object())
    throw io::IoError(fmt::format("{}: no \"trials\" object", path));
  ReferenceFigures ref;
  ref.source =
      j.contains("source") && j.at("source").is_string() ? j.at("source").get<std::string>() : path;
  for (const auto& [name, t] : j.at("trials").items()) {
    BroadErrors e;
    const auto field = [&](const char* key, double& out) {
      if (!t.is_object() || !t.contains(key) || !t.at(key).is_number())
        throw io::IoError(
            fmt::format("{}: trial {}: field {} missing or not a number", path, name, key));
      out = t.at(key).get<double>();
      if (!std::isfinite(out) || out < 0)
        throw io::IoError(fmt::format("{}: trial {}: field {} is {}", path, name, key, out));
    };
    field("total_rmse_deg", e.total_rmse_deg);
    field("heading_rmse_deg", e.heading_rmse_deg);
    field("inclination_rmse_deg", e.inclination_rmse_deg);
    ref.trials[name] = e;
  }
  if (ref.trials.empty()) throw io::IoError(fmt::format("{}: \"trials\" is empty", path));
  return ref;
}

Comparison compare_with_reference(const std::vector<TrialResult>& results,
                                  const ReferenceFigures& ref) {
  Comparison c;
  std::vector<TrialResult> ours, theirs;
  for (const auto& r : results) {
    const auto it = ref.trials.find(r.name);
    if (it == ref.trials.end()) {
      c.missing.push_back(r.name);
      continue;
    }
    TrialComparison t{r.name, r.errors, it->second,
                      r.errors.total_rmse_deg < it->second.total_rmse_deg};
    c.wins += t.win ? 1 : 0;
    c.trials.push_back(t);
    ours.push_back({r.name, r.errors});
    theirs.push_back({r.name, it->second});
  }
  c.ours_mean = mean_errors(ours);
  c.theirs_mean = mean_errors(theirs);
  return c;
}

CrossValidation cross_validate(const std::vector<io::Recording>& recs, const RunOptions& base,
                               const std::vector<TunedParameter>& tuned,
                               const CrossValidationOptions& opt,
                               const std::function<void(const std::string&)>& log) {
  // Folds in the order their first trial appears.
  std::vector<std::string> fold_names;
  std::vector<std::string> fold_of_trial(recs.size());
  for (std::size_t i = 0; i < recs.size(); ++i) {
    const std::string name = trial_name(recs[i].source);
    std::string f = name;
    if (opt.fold_by == FoldBy::kGroup) {
      const auto it = opt.fold_of.find(name);
      if (it == opt.fold_of.end())
        throw std::invalid_argument(
            fmt::format("cross-validation by group: trial {} belongs to no fold", name));
      f = it->second;
    }
    fold_of_trial[i] = f;
    if (std::find(fold_names.begin(), fold_names.end(), f) == fold_names.end())
      fold_names.push_back(f);
  }
  if (fold_names.size() < 2)
    throw std::invalid_argument("cross-validation needs at least two folds");

  CrossValidation cv;
  cv.held_out.resize(recs.size());
  for (const auto& f : fold_names) {
    std::vector<io::Recording> train, test;
    std::vector<std::size_t> test_index;
    Fold fold;
    fold.name = f;
    for (std::size_t i = 0; i < recs.size(); ++i) {
      if (fold_of_trial[i] == f) {
        test.push_back(recs[i]);
        test_index.push_back(i);
        fold.trials.push_back(trial_name(recs[i].source));
      } else {
        train.push_back(recs[i]);
      }
    }
    const TuneResult res = tune_filter(train, base, tuned, opt.tune);
    fold.params = res.params;
    fold.tuned_on_objective = res.objective;
    RunOptions o = base;
    o.params = res.params;
    const auto out = evaluate_trials(test, o, opt.tune.threads);
    for (std::size_t k = 0; k < out.size(); ++k) cv.held_out[test_index[k]] = out[k];
    if (log) {
      std::string p;
      for (const auto& t : tuned)
        p += fmt::format(" {}={:.3g}", t.pointer.substr(1),
                         res.params.at(json::json_pointer(t.pointer)).get<double>());
      log(fmt::format("fold {}: tuned on {} trials {:.3f} deg, held out {:.3f} deg;{}", f,
                      train.size(), res.objective, mean_errors(out).total_rmse_deg, p));
    }
    cv.folds.push_back(std::move(fold));
  }
  cv.mean = mean_errors(cv.held_out);
  return cv;
}

}  // namespace mimu::eval
