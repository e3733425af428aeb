// The paper's Table 2: ZXY error bands holding 95 % of the samples at rest,
// in slow and in fast movement, from a 10-minute hand-held session (the
// paper's experiment 2 lasted 10 min; Table 2 is "@ 100 Hz").
#include <fmt/format.h>

#include "common.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/fusion/registry.hpp"

namespace mimu::exp {

using namespace detail;

ExperimentResult run_table2(const ExperimentOptions& opt) {
  ExperimentResult result;
  Output out(opt, "table2", result);
  sim::ScenarioConfig c = sim::default_config("handheld");
  c.seed = opt.seed;
  c.duration_s = opt.duration_s > 0 ? opt.duration_s : 600.0;
  c.rate_hz = 100.0;  // Table 2's footnote: 100 Hz IMU and OptiTrack
  c.mag_rate_hz = 100.0;
  c.handheld.sudden_fraction = 0.15;  // "fast and slow movements with different amplitude"
  const SimRun s = simulate(c);

  // The split uses the true rate; the first seconds are the initial rest.
  const std::vector<std::string>& filters = fusion::filter_names();
  nlohmann::ordered_json per;
  struct Row {
    std::string name;
    eval::Table2 t;
    double total_rmse;
  };
  std::vector<Row> rows;
  for (const auto& f : filters) {
    const io::Estimates e = run_filter(s, f);
    const eval::Table2 t = eval::table2_bands(e.quat, s.out.quat, s.out.truth_gyr, c.rate_hz);
    const eval::BroadErrors b = eval::broad_errors(e.quat, s.out.quat, s.out.movement);
    auto band = [](const eval::Band& x) {
      return nlohmann::ordered_json{{"yaw_deg", x.yaw_deg},
                                    {"pitch_deg", x.pitch_deg},
                                    {"roll_deg", x.roll_deg},
                                    {"samples", x.samples}};
    };
    per[f] = {{"rest", band(t.rest)},
              {"slow", band(t.slow)},
              {"fast", band(t.fast)},
              {"total_rmse_deg", b.total_rmse_deg}};
    rows.push_back({f, t, b.total_rmse_deg});
  }
  const eval::Table2Options topt;
  auto& fj = result.figures;
  fj["scenario"] = {{"name", "handheld"},
                    {"duration_s", c.duration_s},
                    {"seed", c.seed},
                    {"rate_hz", c.rate_hz},
                    {"sudden_fraction", c.handheld.sudden_fraction},
                    {"sensor", c.sensor.name}};
  fj["split"] = {{"rest_below_dps", topt.rest_below_dps},
                 {"fast_above_dps", topt.fast_above_dps},
                 {"smoothing_s", topt.smoothing_s},
                 {"coverage", topt.coverage}};
  fj["paper"] = {{"rest", {{"yaw_deg", 0.01}, {"pitch_deg", 0.0025}, {"roll_deg", 0.15}}},
                 {"slow", {{"yaw_deg", 0.5}, {"pitch_deg", 0.25}, {"roll_deg", 1.25}}},
                 {"fast", {{"yaw_deg", 5.0}, {"pitch_deg", 4.25}, {"roll_deg", 5.0}}}};
  fj["filters"] = per;

  // One panel per angle: the band per movement class, a line per filter,
  // the paper's EKF#2 values dashed.
  plot::Figure fig;
  fig.title = "Table 2: 95 % error bands (ZXY) at rest, slow and fast movement";
  fig.panel_height = 300;
  const char* names[] = {"yaw", "pitch", "roll"};
  const double paper[3][3] = {{0.01, 0.5, 5}, {0.0025, 0.25, 4.25}, {0.15, 1.25, 5}};
  // Classes are categories, not numbers: named tics, and each filter's
  // points shifted a little within its class so that none hides another.
  const std::size_t n_marks = rows.size() + 1;
  auto dodge = [n_marks](std::size_t i, int k) {
    return k + 0.5 * ((static_cast<double>(i) + 0.5) / static_cast<double>(n_marks) - 0.5);
  };
  for (int a = 0; a < 3; ++a) {
    plot::Panel p;
    p.title = fmt::format("{} error band", names[a]);
    p.xlabel = "movement class";
    p.ylabel = "+-deg (95 %)";
    p.log_y = true;
    p.x_min = -0.5;
    p.x_max = 2.5;
    p.x_tics = {{0, "rest"}, {1, "slow"}, {2, "fast"}};
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const Row& r = rows[i];
      plot::Series marks;
      marks.label = filter_label(r.name);
      marks.color = filter_color(r.name);
      marks.style = "points pt 7 ps 1.6";
      const eval::Band* b[3] = {&r.t.rest, &r.t.slow, &r.t.fast};
      for (int k = 0; k < 3; ++k) {
        marks.x.push_back(dodge(i, k));
        marks.y.push_back(a == 0 ? b[k]->yaw_deg : a == 1 ? b[k]->pitch_deg : b[k]->roll_deg);
      }
      p.series.push_back(marks);
    }
    plot::Series ps;
    ps.label = "paper, EKF#2 (real)";
    ps.color = "#000000";
    ps.style = "points pt 6 ps 2";
    for (int k = 0; k < 3; ++k) {
      ps.x.push_back(dodge(rows.size(), k));
      ps.y.push_back(paper[a][k]);
    }
    p.series.push_back(ps);
    fig.panels.push_back(p);
  }
  const std::string figt = out.figure(fig, "table2_bands.png");

  std::string table =
      "| filter | rest yaw | rest pitch | rest roll | slow yaw | slow pitch | slow roll | fast "
      "yaw | fast pitch | fast roll | total RMSE "
      "|\n|---|---|---|---|---|---|---|---|---|---|---|\n";
  table +=
      "| paper, EKF#2 (real data) | 0.01 | 0.0025 | 0.15 | 0.5 | 0.25 | 1.25 | 5 | 4.25 | 5 | - "
      "|\n";
  for (const Row& r : rows)
    table += fmt::format(
        "| {} | {:.3f} | {:.3f} | {:.3f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | "
        "{:.2f} |\n",
        filter_label(r.name), r.t.rest.yaw_deg, r.t.rest.pitch_deg, r.t.rest.roll_deg,
        r.t.slow.yaw_deg, r.t.slow.pitch_deg, r.t.slow.roll_deg, r.t.fast.yaw_deg,
        r.t.fast.pitch_deg, r.t.fast.roll_deg, r.total_rmse);
  out.finish(fmt::format(
      R"(# Table 2: error bands at rest, slow and fast movement (paper section 6.2)

Simulated: a {:g} s `handheld` session (seed {}, {:g} Hz as in Table 2's footnote,
sensor {}; 15 % sudden gestures). Every filter ran with the node's calibration
and its defaults. Per filter and movement class, +-X (degrees) holding 95 % of
the ZXY yaw, pitch and roll errors against the truth (`eval::table2_bands`);
rest below {:g} deg/s, fast above {:g} deg/s of the true rate smoothed over
{:g} s. Samples: rest {}, slow {}, fast {}.

{}
- `{}`: the bands per class (log scale), a mark per filter and class; open circles, the
  paper's EKF#2 on real data with OptiTrack as reference (whose own noise and
  alignment error are part of it: the simulated truth has neither).
- `figures.json`: the same numbers with sample counts.
)",
      c.duration_s, c.seed, c.rate_hz, c.sensor.name, topt.rest_below_dps, topt.fast_above_dps,
      topt.smoothing_s, rows.front().t.rest.samples, rows.front().t.slow.samples,
      rows.front().t.fast.samples, table, figt));
  return result;
}

}  // namespace mimu::exp
