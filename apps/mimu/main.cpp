// mimu: wearable magnetic-inertial orientation tracking, on the command line.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <exception>

#include "commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"mimu: high-rate wearable MIMU orientation tracking (see README.md)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "mimu " MIMU_VERSION);
  mimu::cli::add_fuse_command(app);
  mimu::cli::add_eval_command(app);
  mimu::cli::add_tune_command(app);
  mimu::cli::add_params_command(app);
  mimu::cli::add_bench_command(app);
  mimu::cli::add_ablation_command(app);
  mimu::cli::add_demo_command(app);
  mimu::cli::add_simulate_command(app);
  mimu::cli::add_experiment_command(app);
  mimu::cli::add_align_command(app);
  mimu::cli::add_calibrate_command(app);
  mimu::cli::add_allan_command(app);
  mimu::cli::add_collect_command(app);
  mimu::cli::add_body_command(app);
  mimu::cli::add_export_command(app);
  mimu::cli::add_plot_command(app);
  mimu::cli::add_hub_command(app);
  mimu::cli::add_client_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    fmt::print(stderr, "mimu: error: {}\n", e.what());
    return 1;
  }
  return 0;
}
