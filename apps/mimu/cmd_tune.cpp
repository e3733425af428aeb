// mimu tune: reproduces a filter's shipped defaults from the BROAD tuning
// split, and reports the held-out split it never saw.
#include <fmt/format.h>

#include <fstream>
#include <iostream>

#include "commands.hpp"
#include "mimu/eval/tuner.hpp"
#include "mimu/fusion/registry.hpp"

namespace mimu::cli {

namespace {
struct TuneArgs {
  FilterOptions filter;
  std::string data_dir;
  std::string output;
  bool print_defaults = false;
  int max_sweeps = 12;
  bool swap = false;
};

std::vector<io::Recording> load_split(const std::string& dir,
                                      const std::vector<std::string>& names) {
  std::vector<std::string> files;
  for (const auto& n : names) files.push_back(dir + "/" + n + ".hdf5");
  return read_recordings(files, false);
}

void run_tune(const TuneArgs& a) {
  if (a.print_defaults) {
    std::cout << fusion::default_params(a.filter.filter).dump(2) << "\n";
    return;
  }
  const std::string dir = a.data_dir.empty() ? default_broad_dir() : a.data_dir;
  auto tune_names = eval::broad_tuning_trials();
  auto hold_names = eval::broad_holdout_trials();
  if (a.swap) std::swap(tune_names, hold_names);
  const auto tune_recs = load_split(dir, tune_names);
  const auto hold_recs = load_split(dir, hold_names);
  eval::RunOptions base = a.filter.to_run_options();
  eval::TuneOptions opt;
  opt.max_sweeps = a.max_sweeps;
  fmt::print(stderr, "tuning {} on {} trials ({} split)\n", base.filter, tune_recs.size(),
             a.swap ? "held-out" : "tuning");
  const auto res =
      eval::tune_filter(tune_recs, base, eval::default_tuned_parameters(base.filter), opt,
                        [](const std::string& l) { fmt::print(stderr, "{}\n", l); });
  eval::RunOptions best = base;
  best.params = res.params;
  const auto hold_before = eval::mean_errors(eval::evaluate_trials(hold_recs, base));
  const auto hold_after = eval::mean_errors(eval::evaluate_trials(hold_recs, best));
  fmt::print("{}: {} evaluations\n", base.filter, res.evaluations);
  fmt::print("  tuned-on trials   : {:.3f} -> {:.3f} deg mean total RMSE\n", res.start_objective,
             res.objective);
  fmt::print("  not-tuned-on trials: {:.3f} -> {:.3f} deg\n", hold_before.total_rmse_deg,
             hold_after.total_rmse_deg);
  nlohmann::json out = {{"filter", base.filter},
                        {"params", res.params},
                        {"tuned_on", tune_names},
                        {"tuned_on_mean_total_rmse_deg", res.objective},
                        {"held_out_mean_total_rmse_deg", hold_after.total_rmse_deg}};
  if (!a.output.empty()) {
    std::ofstream f(a.output);
    if (!f) throw std::runtime_error(a.output + ": cannot write");
    f << out.dump(2) << "\n";
    fmt::print("written to {}\n", a.output);
  } else {
    std::cout << out.dump(2) << "\n";
  }
}
}  // namespace

void add_tune_command(CLI::App& app) {
  auto args = std::make_shared<TuneArgs>();
  CLI::App* cmd = app.add_subcommand(
      "tune", "Tune a filter's parameters on the BROAD tuning split (reproduces the defaults)");
  args->filter.add_to(*cmd);
  cmd->add_option("--data", args->data_dir, "BROAD folder (default: beside the source tree)");
  cmd->add_option("-o,--output", args->output, "Write the tuned parameters (JSON) here");
  cmd->add_option("--max-sweeps", args->max_sweeps, "Passes over all parameters")
      ->capture_default_str();
  cmd->add_flag("--swap", args->swap, "Tune on the held-out split instead (cross-validation)");
  cmd->add_flag("--print-defaults", args->print_defaults, "Print the default parameters and exit");
  cmd->callback([args] { run_tune(*args); });
}

}  // namespace mimu::cli
