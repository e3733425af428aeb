#include "common.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "mimu/eval/offline.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/sim/node_recording.hpp"

namespace mimu::exp::detail {

SimRun simulate(const sim::ScenarioConfig& c) {
  SimRun s;
  s.config = c;
  s.scenario = sim::build_scenario(c);
  s.out = sim::simulate_node(s.scenario, 0, sim::sim_options(c));
  s.rec = sim::to_recording(s.out);
  s.rec.source = fmt::format("simulated {} (seed {})", c.scenario, c.seed);
  return s;
}

io::Estimates run_filter(const io::Recording& rec, const sensor::NodeCalibration& cal,
                         const std::string& filter) {
  eval::RunOptions o;
  o.filter = filter;
  o.calibration = cal;
  return eval::run_filter(rec, o);
}

io::Estimates run_filter(const SimRun& s, const std::string& filter) {
  return run_filter(s.rec, s.out.calibration, filter);
}

std::vector<double> seconds(const std::vector<std::int64_t>& time_ns) {
  std::vector<double> t(time_ns.size());
  for (std::size_t i = 0; i < t.size(); ++i) t[i] = static_cast<double>(time_ns[i]) * 1e-9;
  return t;
}

std::vector<Eigen::Vector3d> euler_deg(const std::vector<Eigen::Vector4d>& q) {
  std::vector<Eigen::Vector3d> e(q.size());
  for (std::size_t i = 0; i < q.size(); ++i) {
    if (!q[i].allFinite()) {
      e[i] = Eigen::Vector3d::Constant(std::nan(""));
      continue;
    }
    const auto a = math::euler_zxy_from_quat<double>(q[i]);
    e[i] = Eigen::Vector3d(a.yaw, a.pitch, a.roll) / math::kRadPerDeg;
  }
  return e;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  std::size_t n = 0;
  for (double x : v)
    if (std::isfinite(x)) {
      s += x * x;
      ++n;
    }
  return n ? std::sqrt(s / static_cast<double>(n)) : std::nan("");
}

std::string filter_color(const std::string& name) {
  if (name == "truth") return "#000000";
  if (name == "ekf1") return "#d62728";
  if (name == "ekf2") return "#1f77b4";
  if (name == "robust") return "#2ca02c";
  if (name == "madgwick") return "#9467bd";
  if (name == "mahony") return "#ff7f0e";
  return "";
}

std::string filter_label(const std::string& name) {
  if (name == "ekf1") return "EKF#1";
  if (name == "ekf2") return "EKF#2";
  return name;
}

plot::Series series(const std::string& label, const std::vector<double>& x,
                    const std::vector<double>& y, std::size_t stride, const std::string& color,
                    double x_lo, double x_hi) {
  plot::Series s;
  s.label = label;
  s.color = color;
  s.line_width = 2;
  stride = std::max<std::size_t>(stride, 1);
  for (std::size_t i = 0; i < x.size() && i < y.size(); i += stride) {
    if (x[i] < x_lo || x[i] > x_hi) continue;
    s.x.push_back(x[i]);
    s.y.push_back(y[i]);
  }
  return s;
}

Output::Output(const ExperimentOptions& opt, const std::string& name, ExperimentResult& result)
    : opt_(opt), result_(result), start_(std::chrono::steady_clock::now()) {
  result_.name = name;
  if (opt.out_dir.empty()) return;
  dir_ = (std::filesystem::path(opt.out_dir) / name).string();
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (ec || !std::filesystem::is_directory(dir_))
    throw std::runtime_error(fmt::format("{}: cannot create the folder ({})", dir_, ec.message()));
}

std::string Output::figure(const plot::Figure& fig, const std::string& file) {
  if (dir_.empty() || !opt_.plots) return file;
  const std::string path = (std::filesystem::path(dir_) / file).string();
  plot::write_figure(fig, path);
  result_.files.push_back(path);
  return file;
}

void Output::finish(const std::string& report_md) {
  result_.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (dir_.empty()) return;
  const std::string json_path = (std::filesystem::path(dir_) / "figures.json").string();
  const std::string md_path = (std::filesystem::path(dir_) / "report.md").string();
  std::ofstream j(json_path);
  j << result_.figures.dump(2) << "\n";
  if (!j) throw std::runtime_error(fmt::format("{}: write failed", json_path));
  std::ofstream m(md_path);
  m << report_md;
  if (!m) throw std::runtime_error(fmt::format("{}: write failed", md_path));
  result_.files.push_back(json_path);
  result_.files.push_back(md_path);
}

}  // namespace mimu::exp::detail
