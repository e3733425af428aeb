// mimu plot: figures of one recording, drawn by gnuplot (plot/plot.hpp):
//   orientation  ZXY angles of a filter against the optical reference, with
//                the error in an inset of each panel (the paper's Figs. 10-12)
//   error        BROAD's error angles over time, the counted (disturbance)
//                phases shaded
//   allan        Allan deviation of every gyro and accelerometer axis of a
//                static log, with the fitted noise model (the paper's Fig. 3)
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "commands.hpp"
#include "mimu/calib/allan_report.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"
#include "mimu/plot/plot.hpp"

namespace mimu::cli {

namespace {
constexpr std::size_t kMaxPoints = 4000;  // per series: enough for the eye, small SVGs
const char* kColors[3] = {"#d62728", "#2ca02c", "#1f77b4"};

struct PlotArgs {
  FilterOptions filter;
  std::string input, output;
};

/// Every k-th sample so that a series has at most kMaxPoints.
std::size_t stride(std::size_t n) {
  return std::max<std::size_t>(1, (n + kMaxPoints - 1) / kMaxPoints);
}

/// A series of angles in degrees; a jump across +-180 deg becomes a gap
/// instead of a vertical line through the panel.
plot::Series angle_series(const std::string& label, const std::vector<double>& t,
                          const std::vector<double>& deg, std::size_t k, bool wraps) {
  plot::Series s;
  s.label = label;
  s.line_width = 1;
  double prev = std::nan("");
  for (std::size_t i = 0; i < t.size(); i += k) {
    if (wraps && std::isfinite(prev) && std::abs(deg[i] - prev) > 180) {
      s.x.push_back(t[i]);
      s.y.push_back(std::nan(""));
    }
    s.x.push_back(t[i]);
    s.y.push_back(deg[i]);
    prev = deg[i];
  }
  return s;
}

/// A symmetric axis bound that holds 99.5 % of |v| (plus a margin): the few
/// samples near gimbal lock, where yaw and roll are ill-defined, would
/// otherwise set the scale of the error panel.
double robust_bound(const std::vector<double>& v) {
  std::vector<double> a;
  for (double x : v)
    if (std::isfinite(x)) a.push_back(std::abs(x));
  if (a.empty()) return 1;
  const auto k = static_cast<std::size_t>(0.995 * static_cast<double>(a.size() - 1));
  std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(k), a.end());
  return std::max(1.0, std::ceil(a[k] * 1.2));
}

struct Fused {
  io::Recording rec;
  io::Estimates est;
  std::vector<double> t;  // s from the first sample
};

Fused fuse_with_reference(const PlotArgs& a) {
  Fused f{io::read_recording(a.input), {}, {}};
  if (!f.rec.has_reference())
    throw std::runtime_error(a.input + ": no reference orientation (opt_quat) to plot against");
  f.est = eval::run_filter(f.rec, a.filter.to_run_options());
  for (auto ns : f.rec.time_ns) f.t.push_back(static_cast<double>(ns - f.rec.time_ns[0]) * 1e-9);
  return f;
}

void plot_orientation(const PlotArgs& a) {
  const Fused f = fuse_with_reference(a);
  const std::size_t n = f.rec.size(), k = stride(n);
  std::array<std::vector<double>, 3> est, ref, err;
  for (std::size_t i = 0; i < n; ++i) {
    const auto e = math::euler_zxy_from_quat<double>(f.est.quat[i]);
    const bool have_ref = f.rec.ref_quat[i].allFinite();
    const auto r = math::euler_zxy_from_quat<double>(have_ref ? f.rec.ref_quat[i] : f.est.quat[i]);
    const double ev[3] = {e.yaw * math::kDegPerRad, e.pitch * math::kDegPerRad,
                          e.roll * math::kDegPerRad};
    const double rv[3] = {r.yaw * math::kDegPerRad, r.pitch * math::kDegPerRad,
                          r.roll * math::kDegPerRad};
    for (int c = 0; c < 3; ++c) {
      est[c].push_back(ev[c]);
      ref[c].push_back(have_ref ? rv[c] : std::nan(""));
      err[c].push_back(have_ref ? math::wrap_angle_deg(ev[c] - rv[c]) : std::nan(""));
    }
  }
  plot::Figure fig;
  fig.title = fmt::format("{}: {} against the optical reference (ZXY Euler angles)",
                          eval::trial_name(a.input), f.est.filter);
  fig.panel_height = 260;
  const char* names[3] = {"yaw", "pitch", "roll"};
  const char* error_colors[3] = {"#2ca02c", "#1f77b4", "#9467bd"};
  // The errors get a panel of their own beneath the angles (the paper's
  // Figs. 10-12 draw them as insets, which hide part of the curves).
  plot::Panel errors;
  errors.title = "error (filter - reference)";
  errors.xlabel = "time (s)";
  errors.ylabel = "error (deg)";
  errors.x_max = f.t.back();
  for (int c = 0; c < 3; ++c) {
    plot::Panel p;
    p.title = names[c];
    p.x_max = f.t.back();
    p.ylabel = fmt::format("{} (deg)", names[c]);
    auto r = angle_series("reference", f.t, ref[c], k, c != 1);
    r.color = "#333333";
    r.line_width = 2;
    auto e = angle_series(f.est.filter, f.t, est[c], k, c != 1);
    e.color = kColors[0];
    e.dashed = true;
    p.series = {r, e};
    fig.panels.push_back(std::move(p));
    auto es = angle_series(names[c], f.t, err[c], k, false);
    es.color = error_colors[c];
    es.line_width = 1;
    errors.series.push_back(es);
    errors.y_max = std::max(errors.y_max, robust_bound(err[c]));
  }
  errors.y_min = -errors.y_max;
  fig.panels.push_back(std::move(errors));
  plot::write_figure(fig, a.output);
}

/// The disturbance kind of a BROAD trial, from trials.json beside it (its
/// group in the "disturbance" category); empty for undisturbed trials or
/// files without trials.json.
std::string disturbance_of(const std::string& input) {
  const auto path = std::filesystem::path(input).parent_path() / "trials.json";
  if (!std::filesystem::exists(path)) return {};
  const nlohmann::json j = read_json_file(path.string());
  const auto groups = eval::read_trial_groups(path.string());
  const auto it = groups.find(eval::trial_name(input));
  if (it == groups.end() || !j.contains("groups")) return {};
  for (const auto& g : j.at("groups"))
    if (g.value("category", "") == "disturbance")
      for (const auto& name : it->second)
        if (name == g.value("name", "")) return name;
  return {};
}

void plot_error(const PlotArgs& a) {
  const Fused f = fuse_with_reference(a);
  const std::size_t n = f.rec.size(), k = stride(n);
  plot::Panel p;
  const std::string kind = disturbance_of(a.input);
  p.title = "error against the optical reference";
  p.xlabel = "time (s)";
  p.ylabel = "error (deg)";
  p.x_max = f.t.back();
  const char* names[3] = {"total", "heading", "inclination"};
  std::array<plot::Series, 3> s;
  for (int c = 0; c < 3; ++c) {
    s[c].label = names[c];
    s[c].line_width = c == 0 ? 2 : 1;
    s[c].color = c == 0 ? "#333333" : kColors[c == 1 ? 0 : 2];
  }
  for (std::size_t i = 0; i < n; i += k) {
    const auto e = eval::error_angles(f.est.quat[i], f.rec.ref_quat[i]);
    const double v[3] = {e.total_deg, e.heading_deg, e.inclination_deg};
    for (int c = 0; c < 3; ++c) {
      s[c].x.push_back(f.t[i]);
      s[c].y.push_back(v[c]);
    }
  }
  p.series.assign(s.begin(), s.end());
  // BROAD's movement mask marks the phases its figures count: in a disturbed
  // trial, the phases with the disturbance.
  const std::string label = kind.empty() ? "movement (counted)" : fmt::format("{} (counted)", kind);
  for (std::size_t i = 0; i < f.rec.movement.size();) {
    if (!f.rec.movement[i]) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < f.rec.movement.size() && f.rec.movement[j]) ++j;
    p.spans.push_back({f.t[i], f.t[j - 1], label, kind.empty() ? "#dde8f4" : "#f4c7c3"});
    i = j;
  }
  if (!f.rec.movement.empty()) {
    const auto e = eval::broad_errors(f.est.quat, f.rec.ref_quat, f.rec.movement);
    p.title = fmt::format(
        "RMSE over the counted phases: total {:.2f}, heading {:.2f}, inclination {:.2f} deg",
        e.total_rmse_deg, e.heading_rmse_deg, e.inclination_rmse_deg);
  }
  plot::Figure fig;
  fig.title = fmt::format("{}: {} error{}", eval::trial_name(a.input), f.est.filter,
                          kind.empty() ? "" : ", disturbance: " + kind);
  fig.panels.push_back(std::move(p));
  fig.panel_height = 420;
  plot::write_figure(fig, a.output);
}

void plot_allan(const PlotArgs& a) {
  const io::Recording rec = io::read_recording(a.input);
  calib::AllanReport r;
  try {
    r = calib::allan_report(rec.gyr, rec.acc, rec.sampling_rate_hz, eval::trial_name(a.input));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("{}: {}", a.input, e.what()));
  }
  plot::Figure fig;
  fig.title =
      fmt::format("{}: Allan deviation, {} samples at {:g} Hz", r.name, r.samples, r.rate_hz);
  for (int gyro = 1; gyro >= 0; --gyro) {
    const calib::TriadAllan& t = gyro ? r.gyr : r.acc;
    const double unit = gyro ? math::kDegPerRad : 1000.0 / math::kStandardGravity;  // deg/s, mg
    plot::Panel p;
    p.title = gyro ? "gyroscope (fit, deg/s: N per sqrt(Hz), B, K per sqrt(s))"
                   : "accelerometer (fit, mg: N per sqrt(Hz), B, K per sqrt(s))";
    p.xlabel = "cluster time tau (s)";
    p.ylabel = gyro ? "Allan deviation (deg/s)" : "Allan deviation (mg)";
    p.log_x = p.log_y = true;
    const char* axes[3] = {"x", "y", "z"};
    for (int c = 0; c < 3; ++c) {
      plot::Series s, fit;
      s.label = axes[c];
      s.color = fit.color = kColors[c];
      fit.label = fmt::format("{} fit: N {:.3g}, B {:.3g}, K {:.3g}", axes[c],
                              t.fits[c].noise_density * unit, t.fits[c].bias_instability * unit,
                              t.fits[c].random_walk * unit);
      fit.dashed = true;
      fit.line_width = 1;
      const auto& nf = t.fits[c];
      for (std::size_t i = 0; i < t.curves[c].tau_s.size(); ++i) {
        const double tau = t.curves[c].tau_s[i];
        s.x.push_back(tau);
        s.y.push_back(t.curves[c].adev[i] * unit);
        const double b = 0.664 * nf.bias_instability;
        fit.x.push_back(tau);
        fit.y.push_back(std::sqrt(nf.noise_density * nf.noise_density / tau + b * b +
                                  nf.random_walk * nf.random_walk * tau / 3) *
                        unit);
      }
      p.series.push_back(std::move(s));
      p.series.push_back(std::move(fit));
    }
    fig.panels.push_back(std::move(p));
  }
  fig.panel_height = 420;
  plot::write_figure(fig, a.output);
}

void add_kind(CLI::App& plot, const char* name, const char* help, bool fused,
              void (*run)(const PlotArgs&)) {
  auto args = std::make_shared<PlotArgs>();
  CLI::App* cmd = plot.add_subcommand(name, help);
  cmd->add_option("input", args->input, "Recording (.hdf5 BROAD layout or .csv)")->required();
  cmd->add_option("-o,--output", args->output, "Figure to write (.png or .svg)")->required();
  if (fused) args->filter.add_to(*cmd);
  cmd->callback([args, run] {
    run(*args);
    fmt::print(stderr, "{}: figure written to {}\n", args->input, args->output);
  });
}

}  // namespace

void add_plot_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("plot", "Figures of a recording (PNG or SVG, via gnuplot)");
  cmd->require_subcommand(1);
  add_kind(*cmd, "orientation",
           "ZXY angles of a filter against the optical reference, errors beneath (Figs. 10-12)",
           true, plot_orientation);
  add_kind(*cmd, "error", "Error angles over time with the counted (disturbance) phases shaded",
           true, plot_error);
  add_kind(*cmd, "allan", "Allan deviation of a static log, with the fitted noise model (Fig. 3)",
           false, plot_allan);
}

}  // namespace mimu::cli
