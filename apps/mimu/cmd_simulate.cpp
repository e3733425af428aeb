// mimu simulate: a simulated session in the BROAD layout, with ground truth.
#include <fmt/format.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "commands.hpp"
#include "mimu/io/file_format.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/sim/node_recording.hpp"
#include "mimu/sim/scenario.hpp"

namespace mimu::cli {
namespace {

namespace fs = std::filesystem;

struct SimulateArgs {
  std::string scenario;
  std::string output;
  int nodes = 0;
  double rate_hz = 0, mag_rate_hz = 0, duration_s = 0;
  std::uint64_t seed = 0;
  std::string sensor;
  bool calibrated = false;
  bool quiet = false;
  CLI::Option* nodes_opt = nullptr;
  CLI::Option* rate_opt = nullptr;
  CLI::Option* mag_rate_opt = nullptr;
  CLI::Option* duration_opt = nullptr;
  CLI::Option* seed_opt = nullptr;
  CLI::Option* sensor_opt = nullptr;
};

// out.hdf5 for one node; out_<node>.hdf5 for several.
std::string node_path(const std::string& out, const std::string& node, std::size_t count) {
  if (count == 1) return out;
  const fs::path p(out);
  return (p.parent_path() / (p.stem().string() + "_" + node + p.extension().string())).string();
}

std::string calibration_path(const std::string& hdf5) {
  const fs::path p(hdf5);
  return (p.parent_path() / (p.stem().string() + ".calibration.json")).string();
}

void run_simulate(const SimulateArgs& a) {
  sim::ScenarioConfig c;
  std::error_code ec;
  const auto names = sim::scenario_names();
  if (std::find(names.begin(), names.end(), a.scenario) != names.end()) {
    c = sim::default_config(a.scenario);
  } else if (fs::is_regular_file(a.scenario, ec)) {
    c = sim::read_scenario_json(a.scenario);
  } else {
    throw std::runtime_error(fmt::format("{}: not a built-in scenario ({}) nor a scenario file",
                                         a.scenario, fmt::join(names, ", ")));
  }
  // Command-line options win over the scenario file.
  if (a.nodes_opt->count() > 0) c.nodes = a.nodes;
  if (a.rate_opt->count() > 0) c.rate_hz = a.rate_hz;
  if (a.mag_rate_opt->count() > 0) c.mag_rate_hz = a.mag_rate_hz;
  if (a.duration_opt->count() > 0) c.duration_s = a.duration_s;
  if (a.seed_opt->count() > 0) c.seed = a.seed;
  if (a.sensor_opt->count() > 0) {
    c.sensor_preset = a.sensor;
    c.sensor = *sim::sensor_preset(a.sensor);
  }
  if (a.calibrated) c.calibrated = true;
  if (io::file_format(a.output) != io::FileFormat::kHdf5)
    throw std::runtime_error(fmt::format("{}: the simulator writes HDF5 (.hdf5 or .h5)", a.output));

  const sim::Scenario sc = sim::build_scenario(c);
  const sim::SimOptions opt = sim::sim_options(c);
  const bool tty = !a.quiet && isatty(STDERR_FILENO) != 0;
  const auto start = std::chrono::steady_clock::now();
  // Nodes are independent (each has its own random streams), so they run on
  // separate threads; the files are the same whatever the thread count.
  const std::size_t count = sc.nodes.size();
  std::vector<double> done(count, 0.0);
  std::vector<std::string> lines(count);
  std::vector<std::exception_ptr> errors(count);
  std::mutex mu;
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < count; i = next++) {
      try {
        sim::Progress progress;
        if (tty) {
          progress = [&, i](double f) {
            const std::lock_guard<std::mutex> lock(mu);
            done[i] = f;
            double total = 0;
            for (double d : done) total += d;
            fmt::print(stderr, "\rsimulating {} ({} node(s)): {:3.0f} %\x1b[K", sc.name, count,
                       100 * total / static_cast<double>(count));
          };
        }
        const sim::NodeOutput out = sim::simulate_node(sc, i, opt, progress);
        const std::string path = node_path(a.output, out.name, count);
        sim::write_simulated_hdf5(path, out);
        const std::string cal = calibration_path(path);
        std::ofstream f(cal, std::ios::binary);
        f << io::calibration_json(out.calibration);
        if (!f) throw std::runtime_error(fmt::format("{}: cannot write the calibration file", cal));
        lines[i] = fmt::format("{} ({} samples, calibration {})", path, out.time_ns.size(), cal);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  const std::size_t threads =
      std::max<std::size_t>(1, std::min<std::size_t>(count, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (tty) fmt::print(stderr, "\r\x1b[K");
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  if (!a.quiet)
    for (const auto& l : lines) fmt::print("{}\n", l);
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!a.quiet)
    fmt::print("{}: {} node(s) x {:g} s at {:g} Hz (magnetometer {:g} Hz), seed {}, in {:.2f} s\n",
               sc.name, sc.nodes.size(), sc.duration_s, opt.rate_hz,
               std::min(opt.mag_rate_hz, opt.rate_hz), opt.seed, secs);
}

}  // namespace

void add_simulate_command(CLI::App& app) {
  auto a = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "Simulate a MIMU session (BROAD-layout HDF5 with ground truth; docs/simulator.md)");
  cmd->add_option("scenario", a->scenario,
                  "Built-in scenario (static, handheld, sudden, tremor, magnetic, walking, "
                  "running) or a scenario JSON file")
      ->required();
  cmd->add_option("-o,--output", a->output,
                  "Output .hdf5 (several nodes: <stem>_<node>.hdf5 each), with "
                  "<stem>.calibration.json beside each file")
      ->required();
  a->nodes_opt =
      cmd->add_option("--nodes", a->nodes, "Number of nodes (default: 1; walking/running 7)")
          ->check(CLI::Range(1, 64));
  a->rate_opt = cmd->add_option("--rate", a->rate_hz, "Node (gyro/accel) rate, Hz (default 1000)")
                    ->check(CLI::Range(1.0, 100000.0));
  a->mag_rate_opt =
      cmd->add_option("--mag-rate", a->mag_rate_hz, "Magnetometer rate, Hz (default 500)")
          ->check(CLI::Range(0.1, 100000.0));
  a->duration_opt = cmd->add_option("--duration", a->duration_s, "Duration, s (default 60)")
                        ->check(CLI::Range(0.001, 1e6));
  a->seed_opt = cmd->add_option("--seed", a->seed, "Random seed (default 1)");
  a->sensor_opt = cmd->add_option("--sensor", a->sensor, "Sensor model preset (default icm20602)")
                      ->check(CLI::IsMember(sim::sensor_preset_names()));
  cmd->add_flag("--calibrated", a->calibrated,
                "No scale/misalignment/bias errors (S = I, b = 0): only noise and drift");
  cmd->add_flag("-q,--quiet", a->quiet, "Print nothing on success");
  cmd->callback([a] { run_simulate(*a); });
}

}  // namespace mimu::cli
