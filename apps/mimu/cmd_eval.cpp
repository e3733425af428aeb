// mimu eval: BROAD's error figures per trial, per group and on average.
#include <fmt/format.h>

#include <unistd.h>
#include <filesystem>
#include <iostream>
#include <set>

#include "commands.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/metrics.hpp"

namespace mimu::cli {

namespace {

struct EvalArgs {
  FilterOptions filter;
  std::vector<std::string> inputs;
  bool json = false;
  std::string split = "all";
  bool quiet = false;
  bool table2 = false;
};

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
  cmd->callback([args] { run_eval(*args); });
}

}  // namespace mimu::cli
