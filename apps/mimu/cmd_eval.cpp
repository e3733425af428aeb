// mimu eval: BROAD's error figures per trial, per group and on average.
#include <fmt/format.h>

#include <unistd.h>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <set>

#include "commands.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/compare.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/eval/tuner.hpp"

namespace mimu::cli {

namespace {

struct EvalArgs {
  FilterOptions filter;
  std::vector<std::string> inputs;
  bool json = false;
  std::string split = "all";
  bool quiet = false;
  bool table2 = false;
  std::string compare;  // reference figures (reference/vqf.json format)
  std::string cv;       // "", "trial" or "group": leave-one-out cross-validation
  int max_sweeps = 6;
};

/// Per trial and per group: ours, theirs, ours minus theirs, and the wins.
void print_comparison(const std::vector<eval::TrialResult>& results,
                      const eval::ReferenceFigures& ref,
                      const std::map<std::string, std::vector<std::string>>& groups,
                      const std::string& label) {
  const auto c = eval::compare_with_reference(results, ref);
  fmt::print("\n{} against {}\n", label, ref.source);
  fmt::print("{:<46} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7}\n", "trial", "total",
             "head", "incl", "ref", "ref h", "ref i", "d total", "d head", "d incl");
  const auto row = [](const std::string& name, const eval::BroadErrors& o,
                      const eval::BroadErrors& t, const std::string& mark) {
    fmt::print(
        "{:<46} {:>7.3f} {:>7.3f} {:>7.3f} | {:>7.3f} {:>7.3f} {:>7.3f} | {:>+7.3f} {:>+7.3f} "
        "{:>+7.3f} {}\n",
        name, o.total_rmse_deg, o.heading_rmse_deg, o.inclination_rmse_deg, t.total_rmse_deg,
        t.heading_rmse_deg, t.inclination_rmse_deg, o.total_rmse_deg - t.total_rmse_deg,
        o.heading_rmse_deg - t.heading_rmse_deg, o.inclination_rmse_deg - t.inclination_rmse_deg,
        mark);
  };
  for (const auto& t : c.trials) row(t.name, t.ours, t.theirs, t.win ? "win" : "");
  row(fmt::format("mean of {} trials", c.trials.size()), c.ours_mean, c.theirs_mean,
      fmt::format("{}/{} wins", c.wins, c.trials.size()));
  if (!groups.empty()) {
    std::vector<std::string> names;
    std::set<std::string> seen;
    for (const auto& t : c.trials)
      if (auto it = groups.find(t.name); it != groups.end())
        for (const auto& g : it->second)
          if (seen.insert(g).second) names.push_back(g);
    fmt::print("\n{:<46} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7}\n",
               "group (mean of trials)", "total", "head", "incl", "ref", "ref h", "ref i",
               "d total", "d head", "d incl");
    for (const auto& g : names) {
      std::vector<eval::TrialResult> ours, theirs;
      int wins = 0;
      for (const auto& t : c.trials) {
        auto it = groups.find(t.name);
        if (it == groups.end() ||
            std::find(it->second.begin(), it->second.end(), g) == it->second.end())
          continue;
        ours.push_back({t.name, t.ours});
        theirs.push_back({t.name, t.theirs});
        wins += t.win ? 1 : 0;
      }
      row(g, eval::mean_errors(ours), eval::mean_errors(theirs),
          fmt::format("{}/{} wins", wins, ours.size()));
    }
  }
  for (const auto& m : c.missing) fmt::print("(no reference figure for {})\n", m);
}

/// The paper's Table 2 over all input trials pooled (its "multiple test
/// sequences"), over samples with a reference.
void print_table2(const std::vector<io::Recording>& recs, const eval::RunOptions& opt) {
  std::vector<Eigen::Vector4d> est, ref;
  std::vector<Eigen::Vector3d> gyr;
  double rate = 0;
  for (const auto& r : recs) {
    const auto e = eval::run_filter(r, opt);
    est.insert(est.end(), e.quat.begin(), e.quat.end());
    ref.insert(ref.end(), r.ref_quat.begin(), r.ref_quat.end());
    gyr.insert(gyr.end(), r.gyr.begin(), r.gyr.end());
    rate = r.sampling_rate_hz;
  }
  const eval::Table2Options t2opt;
  const auto t = eval::table2_bands(est, ref, gyr, rate, t2opt);
  fmt::print(
      "\nTable 2 (ZXY Euler error band holding {:.0f} % of samples, deg; rest < {} deg/s, "
      "fast > {} deg/s)\n",
      t2opt.coverage * 100, t2opt.rest_below_dps, t2opt.fast_above_dps);
  fmt::print("{:<12} {:>10} {:>10} {:>10}\n", "", "at rest", "slow", "fast");
  fmt::print("{:<12} {:>10.2f} {:>10.2f} {:>10.2f}\n", "yaw", t.rest.yaw_deg, t.slow.yaw_deg,
             t.fast.yaw_deg);
  fmt::print("{:<12} {:>10.2f} {:>10.2f} {:>10.2f}\n", "pitch", t.rest.pitch_deg, t.slow.pitch_deg,
             t.fast.pitch_deg);
  fmt::print("{:<12} {:>10.2f} {:>10.2f} {:>10.2f}\n", "roll", t.rest.roll_deg, t.slow.roll_deg,
             t.fast.roll_deg);
  fmt::print("{:<12} {:>10} {:>10} {:>10}\n", "samples", t.rest.samples, t.slow.samples,
             t.fast.samples);
}

nlohmann::json errors_json(const eval::BroadErrors& e) {
  return {{"total_rmse_deg", e.total_rmse_deg},
          {"heading_rmse_deg", e.heading_rmse_deg},
          {"inclination_rmse_deg", e.inclination_rmse_deg}};
}

void print_row(const std::string& name, const eval::BroadErrors& e) {
  fmt::print("{:<48} {:>8.3f} {:>8.3f} {:>8.3f} {:>8}\n", name, e.total_rmse_deg,
             e.heading_rmse_deg, e.inclination_rmse_deg, e.samples);
}

std::vector<eval::TrialResult> subset(const std::vector<eval::TrialResult>& all,
                                      const std::vector<std::string>& names) {
  std::vector<eval::TrialResult> out;
  for (const auto& r : all)
    if (std::find(names.begin(), names.end(), r.name) != names.end()) out.push_back(r);
  return out;
}

void run_eval(const EvalArgs& a) {
  std::vector<std::string> files = eval::expand_inputs(
      a.inputs.empty() ? std::vector<std::string>{default_broad_dir()} : a.inputs);
  if (a.split != "all") {
    const auto& keep =
        a.split == "tune" ? eval::broad_tuning_trials() : eval::broad_holdout_trials();
    std::erase_if(files, [&](const std::string& f) {
      return std::find(keep.begin(), keep.end(), eval::trial_name(f)) == keep.end();
    });
    if (files.empty()) throw std::runtime_error("no input trial belongs to split " + a.split);
  }
  const eval::RunOptions opt = a.filter.to_run_options();
  const bool progress = !a.quiet && files.size() > 1 && isatty(2);
  const auto recs = read_recordings(files, progress);
  for (const auto& r : recs)
    if (!r.has_reference())
      throw std::runtime_error(r.source +
                               ": no reference orientation (opt_quat) to evaluate against");
  const auto groups_file =
      (std::filesystem::path(files.front()).parent_path() / "trials.json").string();
  const auto groups = eval::read_trial_groups(groups_file);
  std::optional<eval::ReferenceFigures> ref;
  if (!a.compare.empty()) ref = eval::read_reference_figures(a.compare);

  if (!a.cv.empty()) {
    // Leave-one-out: each trial's figure comes from parameters tuned on the
    // other trials only (by trial, or by BROAD motion/disturbance group).
    eval::CrossValidationOptions cvo;
    cvo.tune.max_sweeps = a.max_sweeps;
    if (a.cv == "group") {
      cvo.fold_by = eval::FoldBy::kGroup;
      for (const auto& r : recs) {
        const auto name = eval::trial_name(r.source);
        const auto it = groups.find(name);
        if (it == groups.end() || it->second.size() < 3)
          throw std::runtime_error(name + ": no BROAD group in " + groups_file +
                                   " (--cv group needs trials.json beside the trials)");
        cvo.fold_of[name] = it->second[2];  // level 2: rotation/translation/combined/...
      }
    }
    const auto tuned = eval::default_tuned_parameters(opt.filter);
    const auto cv = eval::cross_validate(recs, opt, tuned, cvo, [&](const std::string& l) {
      if (!a.quiet) fmt::print(stderr, "{}\n", l);
    });
    if (a.json) {
      nlohmann::json j = {{"filter", opt.filter},
                          {"cross_validation", a.cv},
                          {"trials", nlohmann::json::array()},
                          {"folds", nlohmann::json::array()}};
      for (const auto& r : cv.held_out) {
        nlohmann::json t = errors_json(r.errors);
        t["name"] = r.name;
        j["trials"].push_back(t);
      }
      for (const auto& f : cv.folds)
        j["folds"].push_back({{"name", f.name},
                              {"held_out", f.trials},
                              {"params", f.params},
                              {"tuned_on_mean_total_rmse_deg", f.tuned_on_objective}});
      j["mean"] = errors_json(cv.mean);
      if (ref) {
        const auto c = eval::compare_with_reference(cv.held_out, *ref);
        j["compare"] = {{"source", ref->source},
                        {"wins", c.wins},
                        {"trials", c.trials.size()},
                        {"reference_mean", errors_json(c.theirs_mean)}};
      }
      std::cout << j.dump(2) << "\n";
      return;
    }
    fmt::print("filter: {}, leave-one-{}-out cross-validation ({} parameters tuned per fold)\n",
               opt.filter, a.cv, tuned.size());
    fmt::print("{:<48} {:>8} {:>8} {:>8}\n", "trial (not tuned on)", "total", "heading", "incl");
    for (const auto& r : cv.held_out) print_row(r.name, r.errors);
    print_row(fmt::format("mean of {} trials, none tuned on", cv.held_out.size()), cv.mean);
    if (ref) print_comparison(cv.held_out, *ref, groups, "cross-validated");
    return;
  }

  const auto results = eval::evaluate_trials(recs, opt, 2, [&](std::size_t d, std::size_t n) {
    if (progress) fmt::print(stderr, "\r{} {}/{} trials\x1b[K", opt.filter, d, n);
  });
  if (progress) fmt::print(stderr, "\r\x1b[K");
  const eval::BroadErrors mean = eval::mean_errors(results);

  if (a.json) {
    nlohmann::json j = {{"filter", opt.filter}, {"trials", nlohmann::json::array()}};
    for (const auto& r : results) {
      nlohmann::json t = errors_json(r.errors);
      t["name"] = r.name;
      t["samples"] = r.errors.samples;
      j["trials"].push_back(t);
    }
    j["mean"] = errors_json(mean);
    if (ref) {
      const auto c = eval::compare_with_reference(results, *ref);
      nlohmann::json d = nlohmann::json::array();
      for (const auto& t : c.trials)
        d.push_back(
            {{"name", t.name},
             {"delta_total_deg", t.ours.total_rmse_deg - t.theirs.total_rmse_deg},
             {"delta_heading_deg", t.ours.heading_rmse_deg - t.theirs.heading_rmse_deg},
             {"delta_inclination_deg", t.ours.inclination_rmse_deg - t.theirs.inclination_rmse_deg},
             {"win", t.win}});
      j["compare"] = {{"source", ref->source},
                      {"wins", c.wins},
                      {"trials", d},
                      {"reference_mean", errors_json(c.theirs_mean)}};
    }
    std::cout << j.dump(2) << "\n";
    return;
  }
  fmt::print("filter: {}{}\n", opt.filter, opt.single_precision ? " (float)" : "");
  fmt::print("{:<48} {:>8} {:>8} {:>8} {:>8}\n", "trial", "total", "heading", "incl", "samples");
  for (const auto& r : results) print_row(r.name, r.errors);
  print_row(fmt::format("mean of {} trials", results.size()), mean);

  // Group figures where BROAD's trials.json sits beside the inputs.
  if (!groups.empty()) {
    std::vector<std::string> names;
    std::set<std::string> seen;
    for (const auto& r : results) {
      auto it = groups.find(r.name);
      if (it == groups.end()) continue;
      for (const auto& g : it->second)
        if (seen.insert(g).second) names.push_back(g);
    }
    fmt::print("\n{:<48} {:>8} {:>8} {:>8} {:>8}\n", "group (mean of trials)", "total", "heading",
               "incl", "trials");
    for (const auto& g : names) {
      std::vector<eval::TrialResult> members;
      for (const auto& r : results) {
        auto it = groups.find(r.name);
        if (it != groups.end() &&
            std::find(it->second.begin(), it->second.end(), g) != it->second.end())
          members.push_back(r);
      }
      auto m = eval::mean_errors(members);
      m.samples = members.size();
      print_row(g, m);
    }
  }
  const auto tune = subset(results, eval::broad_tuning_trials());
  const auto hold = subset(results, eval::broad_holdout_trials());
  if (!tune.empty() && !hold.empty()) {
    fmt::print("\n{:<48} {:>8} {:>8} {:>8} {:>8}\n", "split (mean of trials)", "total", "heading",
               "incl", "trials");
    auto mt = eval::mean_errors(tune), mh = eval::mean_errors(hold);
    mt.samples = tune.size();
    mh.samples = hold.size();
    print_row("tuning split (tuned on)", mt);
    print_row("held-out split (not tuned on)", mh);
  }
  if (ref) print_comparison(results, *ref, groups, "per trial");
  if (a.table2) print_table2(recs, opt);
}

}  // namespace

void add_eval_command(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand(
      "eval", "BROAD error figures (total, heading, inclination RMSE over movement) per trial");
  args->filter.add_to(*cmd);
  cmd->add_option("inputs", args->inputs,
                  "Recordings or folders (default: the BROAD folder beside the source tree)");
  cmd->add_flag("--json", args->json, "Print one JSON document instead of tables");
  cmd->add_option("--split", args->split, "Only the BROAD tuning or held-out trials")
      ->check(CLI::IsMember({"all", "tune", "holdout"}))
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", args->quiet, "No progress on stderr");
  cmd->add_flag("--table2", args->table2,
                "Also print the paper's Table 2 (95 % ZXY Euler error bands: rest, slow, fast)");
  cmd->add_option("--compare", args->compare,
                  "Per-trial figures to compare with (BROAD reference format, e.g. "
                  "reference/vqf.json): deltas per trial and group, and the win count");
  cmd->add_option("--cv", args->cv,
                  "Leave-one-out cross-validation: tune on all trials but one (trial) or one "
                  "BROAD motion/disturbance group (group), report the one left out")
      ->check(CLI::IsMember({"trial", "group"}));
  cmd->add_option("--max-sweeps", args->max_sweeps, "With --cv: tuner passes per fold")
      ->capture_default_str();
  cmd->callback([args] { run_eval(*args); });
}

}  // namespace mimu::cli
