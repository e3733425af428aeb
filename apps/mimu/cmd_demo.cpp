// mimu demo: the main job on data it makes itself. The paper's 7-node
// lower-body suit walks (simulated at 1 kHz, raw readings with each node's
// own S and b), every node is calibrated (Eq. 4-6) and fused with the
// chosen filter, and the accuracy against the simulator's truth is printed
// per segment, beside the paper's EKF#2; a figure of one segment is drawn.
#include <fmt/format.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "commands.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/io/writers.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"
#include "mimu/plot/plot.hpp"
#include "mimu/sim/node_recording.hpp"
#include "mimu/sim/scenario.hpp"

namespace mimu::cli {

namespace {

namespace fs = std::filesystem;

struct DemoArgs {
  std::string scenario = "walking";
  std::string output;
  std::string filter = "robust";
  std::string baseline = "ekf2";
  double duration_s = 60.0;
  std::uint64_t seed = 1;
};

/// Yaw, pitch and roll of estimate and truth for one node.
plot::Figure node_figure(const std::string& node, const io::Recording& rec,
                         const io::Estimates& est, const std::string& filter) {
  plot::Figure fig;
  fig.title = fmt::format("{}: {} against the simulated truth (ZXY Euler angles)", node, filter);
  const char* names[] = {"yaw", "pitch", "roll"};
  for (int k = 0; k < 3; ++k) {
    plot::Panel p;
    p.title = names[k];
    p.xlabel = "time (s)";
    p.ylabel = "degrees";
    plot::Series truth, estimate;
    truth.label = "truth";
    estimate.label = filter;
    truth.color = "#333333";
    estimate.color = "#d62728";
    estimate.dashed = true;
    // Every 10th sample is plenty for a figure of a minute.
    for (std::size_t i = 0; i < rec.size(); i += 10) {
      const double t = static_cast<double>(rec.time_ns[i]) * 1e-9;
      const auto et = math::euler_zxy_from_quat<double>(rec.ref_quat[i]);
      const auto ee = math::euler_zxy_from_quat<double>(est.quat[i]);
      const double tv[] = {et.yaw, et.pitch, et.roll}, ev[] = {ee.yaw, ee.pitch, ee.roll};
      truth.x.push_back(t);
      truth.y.push_back(tv[k] * math::kDegPerRad);
      estimate.x.push_back(t);
      estimate.y.push_back(ev[k] * math::kDegPerRad);
    }
    p.series = {truth, estimate};
    fig.panels.push_back(p);
  }
  return fig;
}

void run_demo(const DemoArgs& a) {
  sim::ScenarioConfig c = sim::default_config(a.scenario);
  c.duration_s = a.duration_s;
  c.seed = a.seed;
  const sim::Scenario sc = sim::build_scenario(c);
  const sim::SimOptions so = sim::sim_options(c);
  const bool tty = isatty(STDERR_FILENO) != 0;
  fmt::print(
      "simulating '{}': {} node(s), {:.0f} s at {:.0f} Hz (magnetometer {:.0f} Hz), {} sensors, "
      "seed {}\n",
      sc.name, sc.nodes.size(), c.duration_s, c.rate_hz, c.mag_rate_hz, c.sensor_preset, c.seed);
  if (!a.output.empty()) fs::create_directories(a.output);

  std::vector<sim::NodeOutput> nodes(sc.nodes.size());
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (tty) fmt::print(stderr, "\rsimulating node {}/{}\x1b[K", i + 1, nodes.size());
    nodes[i] = sim::simulate_node(sc, i, so);
  }
  if (tty) fmt::print(stderr, "\r\x1b[K");

  fmt::print("\n{:<14} {:>8} {:>8} {:>8}   {:>8} {:>8} {:>8}\n", "node", a.filter, "heading",
             "incl", a.baseline, "heading", "incl");
  std::vector<eval::TrialResult> mine, base;
  for (const auto& out : nodes) {
    const io::Recording rec = sim::to_recording(out);
    eval::RunOptions opt;
    opt.filter = a.filter;
    opt.calibration = out.calibration;  // the node's own record (Eq. 4-6)
    io::Estimates est = eval::run_filter(rec, opt);
    opt.filter = a.baseline;
    const io::Estimates est_base = eval::run_filter(rec, opt);
    const auto e = eval::broad_errors(est.quat, rec.ref_quat, rec.movement);
    const auto eb = eval::broad_errors(est_base.quat, rec.ref_quat, rec.movement);
    mine.push_back({out.name, e});
    base.push_back({out.name, eb});
    fmt::print("{:<14} {:>8.2f} {:>8.2f} {:>8.2f}   {:>8.2f} {:>8.2f} {:>8.2f}\n", out.name,
               e.total_rmse_deg, e.heading_rmse_deg, e.inclination_rmse_deg, eb.total_rmse_deg,
               eb.heading_rmse_deg, eb.inclination_rmse_deg);
    if (!a.output.empty()) {
      const std::string stem = (fs::path(a.output) / out.name).string();
      sim::write_simulated_hdf5(stem + ".hdf5", out);
      eval::express_estimates(est, math::EarthFrame::kEnu);
      io::write_estimates(stem + "." + a.filter + ".csv", est);
      if (&out == &nodes.front() && plot::plotting_available())
        plot::write_figure(node_figure(out.name, rec, est, a.filter), stem + ".png");
    }
  }
  const auto m = eval::mean_errors(mine), mb = eval::mean_errors(base);
  fmt::print("{:<14} {:>8.2f} {:>8.2f} {:>8.2f}   {:>8.2f} {:>8.2f} {:>8.2f}\n", "mean",
             m.total_rmse_deg, m.heading_rmse_deg, m.inclination_rmse_deg, mb.total_rmse_deg,
             mb.heading_rmse_deg, mb.inclination_rmse_deg);
  fmt::print("(RMSE in degrees after the initial rest, against the simulator's truth)\n");
  if (!a.output.empty())
    fmt::print("wrote the simulated nodes, the {} estimates and {}.png to {}\n", a.filter,
               nodes.front().name, a.output);
}

}  // namespace

void add_demo_command(CLI::App& app) {
  auto a = std::make_shared<DemoArgs>();
  auto* cmd = app.add_subcommand(
      "demo",
      "Simulate the 7-node suit walking, calibrate and fuse every node, print the accuracy");
  cmd->add_option("--scenario", a->scenario, "Built-in scenario")->capture_default_str();
  cmd->add_option("--filter", a->filter, "Filter to show")->capture_default_str();
  cmd->add_option("--baseline", a->baseline, "Filter to compare with")->capture_default_str();
  cmd->add_option("--duration", a->duration_s, "Seconds")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", a->seed, "Random seed")->capture_default_str();
  cmd->add_option("-o,--output", a->output,
                  "Folder for the simulated nodes, the estimates and a figure");
  cmd->callback([a] { run_demo(*a); });
}

}  // namespace mimu::cli
