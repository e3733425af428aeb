// The subcommands of the `mimu` program; each registers itself on the app.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "mimu/eval/offline.hpp"
#include "mimu/io/recording.hpp"

namespace mimu::cli {

void add_eval_command(CLI::App& app);
void add_fuse_command(CLI::App& app);
void add_tune_command(CLI::App& app);
void add_params_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_ablation_command(CLI::App& app);
void add_demo_command(CLI::App& app);
void add_simulate_command(CLI::App& app);
void add_experiment_command(CLI::App& app);
void add_align_command(CLI::App& app);
void add_calibrate_command(CLI::App& app);
void add_allan_command(CLI::App& app);
void add_collect_command(CLI::App& app);
void add_body_command(CLI::App& app);
void add_export_command(CLI::App& app);
void add_plot_command(CLI::App& app);
void add_hub_command(CLI::App& app);
void add_client_command(CLI::App& app);

// Shared helpers (common.cpp).

/// Reads a JSON parameter file; an error names the file and the position.
nlohmann::json read_json_file(const std::string& path);

/// Filter options shared by fuse, eval and tune.
struct FilterOptions {
  std::string filter = "robust";
  std::string params_file;
  std::string calibration_file;
  std::string gyro_bias = "default";  // default | static | none
  bool single_precision = false;
  bool no_mag = false;
  bool offline = false;
  std::string mag_repeats = "default";  // default | skip | use
  void add_to(CLI::App& cmd);
  eval::RunOptions to_run_options() const;
};

/// Reads recordings, reporting progress on stderr when there are several.
std::vector<io::Recording> read_recordings(const std::vector<std::string>& files, bool progress);

/// The default BROAD folder compiled in (../shared/data/broad of the source).
std::string default_broad_dir();

}  // namespace mimu::cli
