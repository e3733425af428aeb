// mimu allan: Allan deviation of every gyro and accelerometer axis of a
// static recording, its noise terms, a Kalibr imu.yaml and the log-log plot
// of the paper's Figure 3 (optionally overlaying a second sensor).
#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <numbers>

#include "commands.hpp"
#include "mimu/calib/allan_report.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/math/units.hpp"
#include "mimu/plot/plot.hpp"

namespace mimu::cli {
namespace {

namespace fs = std::filesystem;

struct AllanArgs {
  std::string input, output, overlay;
  int points_per_decade = 10;
  bool no_plot = false, quiet = false;
};

calib::AllanReport report_for(const std::string& path, int ppd) {
  const io::Recording rec = io::read_recording(path);
  calib::AllanOptions o;
  o.points_per_decade = ppd;
  try {
    return calib::allan_report(rec.gyr, rec.acc, rec.sampling_rate_hz,
                               fs::path(path).filename().string(), o);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("{}: {}", path, e.what()));
  }
}

// Gyro in deg/s and accelerometer in mg, as datasheets and the paper's
// Figure 3 show them.
plot::Panel panel(const std::vector<const calib::AllanReport*>& reps, bool gyro) {
  plot::Panel p;
  p.title = gyro ? "Gyroscope" : "Accelerometer";
  p.xlabel = "cluster time tau (s)";
  p.ylabel = gyro ? "Allan deviation (deg/s)" : "Allan deviation (mg)";
  p.log_x = p.log_y = true;
  const char* colors[3] = {"#d62728", "#2ca02c", "#1f77b4"};
  const char* axes[3] = {"x", "y", "z"};
  const double unit = gyro ? 1.0 / math::kRadPerDeg : 1000.0 / 9.80665;
  for (std::size_t r = 0; r < reps.size(); ++r) {
    const calib::TriadAllan& t = gyro ? reps[r]->gyr : reps[r]->acc;
    for (std::size_t a = 0; a < 3; ++a) {
      plot::Series s;
      s.label = reps.size() > 1 ? fmt::format("{} {}", reps[r]->name, axes[a]) : axes[a];
      s.x = t.curves[a].tau_s;
      for (double v : t.curves[a].adev) s.y.push_back(v * unit);
      s.color = colors[a];
      s.dashed = r > 0;
      p.series.push_back(std::move(s));
    }
  }
  return p;
}

void run_allan(const AllanArgs& a) {
  const calib::AllanReport main = report_for(a.input, a.points_per_decade);
  std::optional<calib::AllanReport> other;
  if (!a.overlay.empty()) other = report_for(a.overlay, a.points_per_decade);
  fs::create_directories(a.output);
  const fs::path dir(a.output);
  auto write = [](const fs::path& p, const std::string& text) {
    std::ofstream out(p);
    out << text;
    if (!out) throw std::runtime_error(fmt::format("{}: cannot write", p.string()));
  };
  write(dir / "imu.yaml", calib::kalibr_imu_yaml(main));
  nlohmann::json j = calib::allan_json(main);
  if (other) {
    write(dir / "imu_overlay.yaml", calib::kalibr_imu_yaml(*other));
    j = {{"main", j}, {"overlay", calib::allan_json(*other)}};
  }
  write(dir / "allan.json", j.dump(2) + "\n");
  std::string plotted;
  if (!a.no_plot) {
    std::vector<const calib::AllanReport*> reps = {&main};
    if (other) reps.push_back(&*other);
    plot::Figure fig;
    fig.title =
        other ? fmt::format("Allan deviation: {} (solid) and {} (dashed)", main.name, other->name)
              : fmt::format("Allan deviation: {}", main.name);
    fig.panels = {panel(reps, true), panel(reps, false)};
    const std::string png = (dir / "allan.png").string();
    plot::write_figure(fig, png);
    plotted = png;
  }
  if (a.quiet) return;
  auto table = [&](const calib::AllanReport& r) {
    fmt::print("{} ({} samples at {:g} Hz)\n", r.name, r.samples, r.rate_hz);
    fmt::print("  {:<6} {:>16} {:>16} {:>18}\n", "axis", "N", "B", "K");
    const char* axes[3] = {"x", "y", "z"};
    for (std::size_t i = 0; i < 3; ++i) {
      const auto& f = r.gyr.fits[i];
      fmt::print("  gyr {} {:>10.5f} d/s/rtHz {:>10.3f} deg/h {:>12.3e} d/s/rts\n", axes[i],
                 f.noise_density / math::kRadPerDeg, f.bias_instability / math::kRadPerDeg * 3600,
                 f.random_walk / math::kRadPerDeg);
    }
    for (std::size_t i = 0; i < 3; ++i) {
      const auto& f = r.acc.fits[i];
      fmt::print("  acc {} {:>10.1f} ug/rtHz   {:>10.1f} ug    {:>12.3e} m/s2/rts\n", axes[i],
                 f.noise_density / 9.80665e-6, f.bias_instability / 9.80665e-6, f.random_walk);
    }
  };
  table(main);
  if (other) table(*other);
  fmt::print("wrote {}/imu.yaml, {}/allan.json{}\n", a.output, a.output,
             plotted.empty() ? "" : ", " + plotted);
}

}  // namespace

void add_allan_command(CLI::App& app) {
  auto a = std::make_shared<AllanArgs>();
  CLI::App* cmd = app.add_subcommand(
      "allan", "Allan deviation of a static recording: noise terms, imu.yaml, plot (Fig. 3)");
  cmd->add_option("input", a->input, "Static recording (.hdf5 or .csv)")->required();
  cmd->add_option("-o,--output", a->output, "Output folder")->required();
  cmd->add_option("--overlay", a->overlay, "A second sensor's static recording, drawn dashed");
  cmd->add_option("--points-per-decade", a->points_per_decade, "Cluster times per decade")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_flag("--no-plot", a->no_plot, "Skip the PNG (no gnuplot needed)");
  cmd->add_flag("-q,--quiet", a->quiet, "Print nothing on success");
  cmd->callback([a] { run_allan(*a); });
}

}  // namespace mimu::cli
