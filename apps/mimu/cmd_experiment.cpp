// mimu experiment: the paper's experiments on simulated sessions
// (docs/experiments.md).
#include <fmt/format.h>

#include "commands.hpp"
#include "mimu/exp/experiments.hpp"
#include "mimu/plot/plot.hpp"

namespace mimu::cli {
namespace {

struct ExperimentArgs {
  std::string name;
  std::string output;
  std::uint64_t seed = 1;
  double duration_s = 0;
  bool no_plots = false;
  bool quiet = false;
};

void run(const ExperimentArgs& a) {
  exp::ExperimentOptions opt;
  opt.out_dir = a.output;
  opt.seed = a.seed;
  opt.duration_s = a.duration_s;
  opt.plots = !a.no_plots;
  if (opt.plots && !plot::plotting_available())
    throw std::runtime_error(
        "gnuplot is not installed (scripts/install-deps.sh); pass --no-plots for the numbers only");
  const std::vector<std::string> names =
      a.name == "all" ? exp::experiment_names() : std::vector<std::string>{a.name};
  double total = 0;
  for (const auto& n : names) {
    const exp::ExperimentResult r = exp::run_experiment(n, opt);
    total += r.seconds;
    if (!a.quiet)
      fmt::print("{}: {} file(s) in {}/{} ({:.1f} s)\n", n, r.files.size(), a.output, n, r.seconds);
  }
  if (!a.quiet && names.size() > 1) fmt::print("all: {:.1f} s\n", total);
}

}  // namespace

void add_experiment_command(CLI::App& app) {
  auto a = std::make_shared<ExperimentArgs>();
  CLI::App* cmd = app.add_subcommand(
      "experiment",
      "Reproduce the paper's experiments on simulated sessions (report.md, figures.json, PNGs)");
  std::vector<std::string> names = exp::experiment_names();
  names.push_back("all");
  cmd->add_option("name", a->name, "rate, optical, acceleration, magnetic, table2 or all")
      ->required()
      ->check(CLI::IsMember(names));
  cmd->add_option("-o,--output", a->output, "Output folder (DIR/<name>/ per experiment)")
      ->required();
  cmd->add_option("--seed", a->seed, "Random seed of the simulated sessions")
      ->capture_default_str();
  cmd->add_option("--duration", a->duration_s,
                  "Simulated duration in s (default: each experiment's own, 60-600 s)")
      ->check(CLI::Range(1.0, 1e5));
  cmd->add_flag("--no-plots", a->no_plots, "Write report.md and figures.json only");
  cmd->add_flag("-q,--quiet", a->quiet, "Print nothing on success");
  cmd->callback([a] { run(*a); });
}

}  // namespace mimu::cli
