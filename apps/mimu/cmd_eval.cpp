// mimu eval: BROAD's error figures per trial, per group and on average.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <set>
#include <unistd.h>

#include "commands.hpp"
#include "mimu/eval/benchmark.hpp"

namespace mimu::cli {

namespace {

struct EvalArgs {
  FilterOptions filter;
  std::vector<std::string> inputs;
  bool json = false;
  std::string split = "all";
  bool quiet = false;
};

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
  std::vector<std::string> files =
      eval::expand_inputs(a.inputs.empty() ? std::vector<std::string>{default_broad_dir()}
                                           : a.inputs);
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
      throw std::runtime_error(r.source + ": no reference orientation (opt_quat) to evaluate against");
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
    std::cout << j.dump(2) << "\n";
    return;
  }
  fmt::print("filter: {}{}\n", opt.filter, opt.single_precision ? " (float)" : "");
  fmt::print("{:<48} {:>8} {:>8} {:>8} {:>8}\n", "trial", "total", "heading", "incl", "samples");
  for (const auto& r : results) print_row(r.name, r.errors);
  print_row(fmt::format("mean of {} trials", results.size()), mean);

  // Group figures where BROAD's trials.json sits beside the inputs.
  const auto groups_file =
      (std::filesystem::path(files.front()).parent_path() / "trials.json").string();
  const auto groups = eval::read_trial_groups(groups_file);
  if (!groups.empty()) {
    std::vector<std::string> names;
    std::set<std::string> seen;
    for (const auto& r : results) {
      auto it = groups.find(r.name);
      if (it == groups.end()) continue;
      for (const auto& g : it->second)
        if (seen.insert(g).second) names.push_back(g);
    }
    fmt::print("\n{:<48} {:>8} {:>8} {:>8} {:>8}\n", "group (mean of trials)", "total",
               "heading", "incl", "trials");
    for (const auto& g : names) {
      std::vector<eval::TrialResult> members;
      for (const auto& r : results) {
        auto it = groups.find(r.name);
        if (it != groups.end() && std::find(it->second.begin(), it->second.end(), g) !=
                                      it->second.end())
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
  cmd->callback([args] { run_eval(*args); });
}

}  // namespace mimu::cli
