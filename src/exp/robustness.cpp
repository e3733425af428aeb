// Experiments 3 and 4 (section 5; Figures 13 and 14): EKF#1 against EKF#2
// (and the robust filter) during strong body accelerations and tremor
// (pitch and roll), and under soft- and hard-iron disturbances at rest
// (yaw, with the field norm). The paper draws the filters with an offset
// because they overlap; here they share the axes with the truth and get an
// error panel of their own.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common.hpp"
#include "mimu/eval/metrics.hpp"

namespace mimu::exp {
namespace {

using namespace detail;
using Eigen::Vector3d;

const std::vector<std::string> kFilters = {"ekf1", "ekf2", "robust"};

struct Compared {
  std::vector<double> t;
  std::vector<Vector3d> truth;               // yaw, pitch, roll (deg)
  std::vector<std::vector<Vector3d>> est;    // per filter
  std::vector<std::vector<Vector3d>> err;    // wrapped estimate - truth (deg)
  std::vector<std::vector<double>> heading;  // BROAD heading error (deg)
};

Compared compare(const SimRun& s) {
  Compared c;
  c.t = seconds(s.out.time_ns);
  c.truth = euler_deg(s.out.quat);
  for (const auto& f : kFilters) {
    const io::Estimates e = run_filter(s, f);
    auto eu = euler_deg(e.quat);
    std::vector<Vector3d> er(eu.size());
    std::vector<double> hd(eu.size());
    for (std::size_t k = 0; k < eu.size(); ++k) {
      for (int i = 0; i < 3; ++i) er[k][i] = wrap_angle_deg(eu[k][i] - c.truth[k][i]);
      hd[k] = eval::error_angles(e.quat[k], s.out.quat[k]).heading_deg;
    }
    c.est.push_back(std::move(eu));
    c.err.push_back(std::move(er));
    c.heading.push_back(std::move(hd));
  }
  return c;
}

std::vector<double> component(const std::vector<Vector3d>& v, int i) {
  std::vector<double> y(v.size());
  for (std::size_t k = 0; k < v.size(); ++k) y[k] = v[k][i];
  return y;
}

/// The part of an error that follows the accelerations: the error minus its
/// centred moving average over `window` samples (what Figure 13 shows as
/// EKF#1's jitter; a slow offset, e.g. convergence after a rejected phase,
/// is left out).
std::vector<double> high_pass(const std::vector<double>& v, std::size_t window) {
  const std::size_t n = v.size(), half = window / 2;
  std::vector<double> prefix(n + 1, 0.0), out(n);
  for (std::size_t k = 0; k < n; ++k) prefix[k + 1] = prefix[k] + v[k];
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t a = k >= half ? k - half : 0, b = std::min(n, k + half + 1);
    out[k] = v[k] - (prefix[b] - prefix[a]) / static_cast<double>(b - a);
  }
  return out;
}

std::vector<double> masked(const std::vector<double>& v, const std::vector<bool>& m) {
  std::vector<double> out;
  for (std::size_t k = 0; k < v.size(); ++k)
    if (m[k]) out.push_back(v[k]);
  return out;
}

plot::Panel angle_panel(const Compared& c, int axis, const std::string& title, std::size_t stride,
                        double lo = -1e300, double hi = 1e300) {
  plot::Panel p;
  p.title = title;
  p.xlabel = "time (s)";
  p.ylabel = "deg";
  p.series.push_back(
      series("truth", c.t, component(c.truth, axis), stride, filter_color("truth"), lo, hi));
  for (std::size_t f = 0; f < kFilters.size(); ++f) {
    plot::Series s = series(filter_label(kFilters[f]), c.t, component(c.est[f], axis), stride,
                            filter_color(kFilters[f]), lo, hi);
    s.line_width = 1;
    p.series.push_back(s);
  }
  return p;
}

plot::Panel error_panel(const Compared& c, int axis, const std::string& title, std::size_t stride,
                        double lo = -1e300, double hi = 1e300) {
  plot::Panel p;
  p.title = title;
  p.xlabel = "time (s)";
  p.ylabel = "error (deg)";
  for (std::size_t f = 0; f < kFilters.size(); ++f) {
    plot::Series s = series(filter_label(kFilters[f]), c.t, component(c.err[f], axis), stride,
                            filter_color(kFilters[f]), lo, hi);
    s.line_width = 1;
    p.series.push_back(s);
  }
  return p;
}

std::string filter_table(const nlohmann::ordered_json& per_filter,
                         const std::vector<std::pair<std::string, std::string>>& cols) {
  std::string s = "| filter |";
  for (const auto& c : cols) s += " " + c.second + " |";
  s += "\n|---|";
  for (std::size_t i = 0; i < cols.size(); ++i) s += "---|";
  s += "\n";
  for (const auto& f : kFilters) {
    s += "| " + filter_label(f) + " |";
    for (const auto& c : cols)
      s += fmt::format(" {:.3f} |", per_filter.at(f).at(c.first).get<double>());
    s += "\n";
  }
  return s;
}

}  // namespace

ExperimentResult run_acceleration(const ExperimentOptions& opt) {
  ExperimentResult result;
  Output out(opt, "acceleration", result);
  // The tremor scenario (4-12 Hz vibration on every rest) with a share of
  // sudden gestures for the strong body accelerations between rests.
  sim::ScenarioConfig c = sim::default_config("tremor");
  c.seed = opt.seed;
  c.duration_s = opt.duration_s > 0 ? opt.duration_s : 60.0;
  c.handheld.sudden_fraction = 0.4;
  const SimRun s = simulate(c);
  const Compared cmp = compare(s);

  // Acceleration phases: true linear acceleration above 0.5 m/s^2 (gestures,
  // sudden moves and tremor alike), after the initial rest.
  const std::size_t n = cmp.t.size();
  std::vector<bool> acc_phase(n), moving(n);
  std::vector<double> lin(n), fnorm(n);
  for (std::size_t k = 0; k < n; ++k) {
    const Vector3d a =
        math::rotate<double>(s.out.quat[k], s.out.truth_acc[k]) - Vector3d(0, 0, c.gravity);
    lin[k] = a.norm();
    fnorm[k] = s.out.calibration.acc.apply(s.out.acc[k]).norm() / c.gravity;
    moving[k] = s.out.movement[k] != 0;
    acc_phase[k] = moving[k] && lin[k] > 0.5;
  }
  nlohmann::ordered_json per;
  for (std::size_t f = 0; f < kFilters.size(); ++f) {
    const auto pitch = component(cmp.err[f], 1), roll = component(cmp.err[f], 2);
    const auto window = static_cast<std::size_t>(c.rate_hz);  // 1 s
    per[kFilters[f]] = {
        {"pitch_following_rms_acc_phases_deg", rms(masked(high_pass(pitch, window), acc_phase))},
        {"roll_following_rms_acc_phases_deg", rms(masked(high_pass(roll, window), acc_phase))},
        {"pitch_rms_acc_phases_deg", rms(masked(pitch, acc_phase))},
        {"roll_rms_acc_phases_deg", rms(masked(roll, acc_phase))},
        {"pitch_p95_acc_phases_deg", percentile(masked(
                                                    [&] {
                                                      auto a = pitch;
                                                      for (auto& x : a) x = std::abs(x);
                                                      return a;
                                                    }(),
                                                    acc_phase),
                                                0.95)},
        {"pitch_rms_all_deg", rms(masked(pitch, moving))},
        {"roll_rms_all_deg", rms(masked(roll, moving))}};
  }
  std::size_t acc_samples = 0;
  double peak_lin = 0;
  for (std::size_t k = 0; k < n; ++k) {
    acc_samples += acc_phase[k] ? 1 : 0;
    peak_lin = std::max(peak_lin, lin[k]);
  }
  auto& fj = result.figures;
  fj["scenario"] = {{"name", "tremor"},     {"duration_s", c.duration_s},
                    {"seed", c.seed},       {"sudden_fraction", c.handheld.sudden_fraction},
                    {"rate_hz", c.rate_hz}, {"sensor", c.sensor.name}};
  fj["acceleration_threshold_m_s2"] = 0.5;
  fj["acceleration_phase_samples"] = acc_samples;
  fj["peak_linear_acceleration_m_s2"] = peak_lin;
  fj["filters"] = per;
  const double e1 = per["ekf1"]["pitch_following_rms_acc_phases_deg"].get<double>();
  const double e2 = per["ekf2"]["pitch_following_rms_acc_phases_deg"].get<double>();
  fj["ekf2_over_ekf1_pitch_following"] = e2 / e1;
  fj["ekf2_over_ekf1_pitch_rms"] = per["ekf2"]["pitch_rms_acc_phases_deg"].get<double>() /
                                   per["ekf1"]["pitch_rms_acc_phases_deg"].get<double>();

  const std::size_t stride = std::max<std::size_t>(1, n / 20000);
  plot::Figure f13;
  f13.title = "Fig. 13: EKF#1 and EKF#2 under body accelerations and tremor";
  plot::Panel pa;
  pa.title = "specific force norm (calibrated accelerometer)";
  pa.xlabel = "time (s)";
  pa.ylabel = "|f| (g)";
  pa.series.push_back(series("|f|", cmp.t, fnorm, stride, "#7f7f7f"));
  f13.panels = {pa, angle_panel(cmp, 1, "pitch (ZXY)", stride),
                error_panel(cmp, 1, "pitch error", stride),
                error_panel(cmp, 2, "roll error", stride)};
  const std::string fig13 = out.figure(f13, "fig13_acceleration.png");
  // A zoom on 12 s after the initial rest: tremor rests and a few moves.
  const double z0 = c.handheld.initial_rest_s + 2.0, z1 = std::min(c.duration_s, z0 + 12.0);
  plot::Figure fz;
  fz.title = "Fig. 13 (zoom): pitch during gestures and tremor";
  plot::Panel za = pa;
  za.series = {series("|f|", cmp.t, fnorm, 1, "#7f7f7f", z0, z1)};
  fz.panels = {za, angle_panel(cmp, 1, "pitch (ZXY)", 1, z0, z1),
               error_panel(cmp, 1, "pitch error", 1, z0, z1)};
  const std::string figz = out.figure(fz, "fig13_zoom.png");

  out.finish(fmt::format(
      R"(# Experiment 3: robustness against body acceleration (paper section 5, Figure 13)

Simulated: the `tremor` hand-held scenario ({:g} s, seed {}, {:g} Hz, sensor {}):
gestures between rest positions, 40 % of them sudden (peak linear
acceleration {:.1f} m/s^2 in this session), and tremor-like vibration of 4-12 Hz
on every rest. EKF#1, EKF#2 and the robust filter ran with the node's
calibration and their default settings. Acceleration phases: true linear
acceleration above 0.5 m/s^2 ({} samples). "Following" is the part of the
error that follows the accelerations: the error minus its 1 s centred moving
average (what Figure 13 shows: EKF#1's pitch moves with every acceleration,
EKF#2's stays smooth); "rms" is the whole error, slow offsets included
(EKF#2 pays for rejecting the accelerometer with a slower return after long
sudden moves, so its whole-error advantage varies from session to session).

{}
EKF#2 / EKF#1 during acceleration phases, pitch following: {:.2f}; pitch rms: {:.2f}.

- `{}`: the specific-force norm (in g: spikes are the sudden moves, the fuzz
  the tremor), the pitch of the truth and the three filters, and their pitch
  and roll errors. EKF#1 follows every acceleration into its pitch; EKF#2's
  adaptive accelerometer covariance (Eq. 13) rejects most of it.
- `{}`: 12 s of the same, closer.
- `figures.json`: the table's numbers.
)",
      c.duration_s, c.seed, c.rate_hz, c.sensor.name, peak_lin, acc_samples,
      filter_table(per, {{"pitch_following_rms_acc_phases_deg", "pitch following, acc. (deg)"},
                         {"roll_following_rms_acc_phases_deg", "roll following, acc. (deg)"},
                         {"pitch_rms_acc_phases_deg", "pitch rms, acc. phases (deg)"},
                         {"roll_rms_acc_phases_deg", "roll rms, acc. phases (deg)"},
                         {"pitch_p95_acc_phases_deg", "pitch 95 %, acc. phases (deg)"},
                         {"pitch_rms_all_deg", "pitch rms, all (deg)"},
                         {"roll_rms_all_deg", "roll rms, all (deg)"}}),
      e2 / e1, fj["ekf2_over_ekf1_pitch_rms"].get<double>(), fig13, figz));
  return result;
}

ExperimentResult run_magnetic(const ExperimentOptions& opt) {
  ExperimentResult result;
  Output out(opt, "magnetic", result);
  sim::ScenarioConfig c = sim::default_config("magnetic");
  c.seed = opt.seed;
  c.duration_s = opt.duration_s > 0 ? opt.duration_s : 90.0;
  const SimRun s = simulate(c);
  const Compared cmp = compare(s);
  const std::size_t n = cmp.t.size();
  if (s.scenario.env.disturbances.empty())
    throw std::runtime_error("magnetic experiment: no disturbance placed (session too short?)");

  std::vector<bool> soft(n, false), hard(n, false), any(n, false);
  for (const auto& d : s.scenario.env.disturbances)
    for (std::size_t k = 0; k < n; ++k)
      if (d.active(cmp.t[k])) {
        (d.kind == sim::Disturbance::Kind::kFerrous ? soft : hard)[k] = true;
        any[k] = true;
      }
  nlohmann::ordered_json per;
  for (std::size_t f = 0; f < kFilters.size(); ++f) {
    const auto yaw = component(cmp.err[f], 0);
    std::vector<double> undisturbed;
    std::vector<bool> calm(n);
    for (std::size_t k = 0; k < n; ++k) calm[k] = !any[k] && s.out.movement[k] != 0;
    per[kFilters[f]] = {{"yaw_rms_disturbed_deg", rms(masked(yaw, any))},
                        {"yaw_rms_soft_iron_deg", rms(masked(yaw, soft))},
                        {"yaw_rms_hard_iron_deg", rms(masked(yaw, hard))},
                        {"heading_rms_disturbed_deg", rms(masked(cmp.heading[f], any))},
                        {"yaw_rms_undisturbed_deg", rms(masked(yaw, calm))}};
  }
  std::vector<double> mnorm_t, mnorm;
  double peak = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (!s.out.mag[k].allFinite()) continue;
    const double v = s.out.calibration.mag.apply(s.out.mag[k]).norm();
    mnorm_t.push_back(cmp.t[k]);
    mnorm.push_back(v / 25.0);  // the paper maps 25 uT to 1
    peak = std::max(peak, v);
  }
  nlohmann::ordered_json dist = nlohmann::ordered_json::array();
  std::size_t n_soft = 0, n_hard = 0;
  for (const auto& d : s.scenario.env.disturbances) {
    const bool ferrous = d.kind == sim::Disturbance::Kind::kFerrous;
    (ferrous ? n_soft : n_hard)++;
    dist.push_back({{"type", ferrous ? "ferrous (soft iron)" : "magnet (hard iron)"},
                    {"t_start_s", d.t_start_s},
                    {"t_end_s", d.t_end_s}});
  }
  auto& fj = result.figures;
  fj["scenario"] = {
      {"name", "magnetic"},   {"duration_s", c.duration_s},   {"seed", c.seed},
      {"rate_hz", c.rate_hz}, {"mag_rate_hz", c.mag_rate_hz}, {"sensor", c.sensor.name}};
  fj["disturbances"] = dist;
  fj["peak_field_ut"] = peak;
  fj["filters"] = per;
  const double e1 = per["ekf1"]["yaw_rms_disturbed_deg"].get<double>();
  const double e2 = per["ekf2"]["yaw_rms_disturbed_deg"].get<double>();
  fj["ekf2_over_ekf1_yaw"] = e2 / e1;

  const std::size_t stride = std::max<std::size_t>(1, n / 20000);
  plot::Figure f14;
  f14.title = "Fig. 14: EKF#1 and EKF#2 under soft- and hard-iron disturbances";
  plot::Panel pm;
  pm.title = "magnetic field norm (calibrated magnetometer; 25 uT = 1)";
  pm.xlabel = "time (s)";
  pm.ylabel = "|m| / 25 uT";
  pm.log_y = true;
  pm.series.push_back(
      series("|m|", mnorm_t, mnorm, std::max<std::size_t>(1, mnorm.size() / 20000), "#7f7f7f"));
  f14.panels = {pm, angle_panel(cmp, 0, "yaw (ZXY)", stride),
                error_panel(cmp, 0, "yaw error", stride)};
  const std::string fig14 = out.figure(f14, "fig14_magnetic.png");

  out.finish(fmt::format(
      R"(# Experiment 4: magnetic disturbances (paper section 5, Figure 14)

Simulated: the `magnetic` hand-held scenario ({:g} s, seed {}, {:g} Hz, magnetometer
{:g} Hz, sensor {}): gestures between rests of 4-6 s; during the rests,
alternately a 5 cm ferrous cube 5-8 cm from the sensor ({} soft-iron
disturbances: a small change of the field norm) and a neodymium stack giving
100-500 uT at the sensor ({} hard-iron disturbances: sharp spikes; peak field
{:.0f} uT). EKF#1, EKF#2 and the robust filter ran with the node's
calibration and their defaults.

{}
EKF#2 / EKF#1 yaw rms during disturbances: {:.2f}.

- `{}`: the field norm (25 uT = 1, log scale: the small bumps are the
  ferrous block, the spikes the magnets), the yaw of the truth and the
  filters, and their yaw errors. EKF#1 turns towards every disturbed field;
  EKF#2 (Eq. 18-20) is hardly moved.
- `figures.json`: the numbers, and when each disturbance was.
)",
      c.duration_s, c.seed, c.rate_hz, c.mag_rate_hz, c.sensor.name, n_soft, n_hard, peak,
      filter_table(per, {{"yaw_rms_disturbed_deg", "yaw rms, disturbed (deg)"},
                         {"yaw_rms_soft_iron_deg", "soft iron (deg)"},
                         {"yaw_rms_hard_iron_deg", "hard iron (deg)"},
                         {"heading_rms_disturbed_deg", "heading rms, disturbed (deg)"},
                         {"yaw_rms_undisturbed_deg", "yaw rms, undisturbed (deg)"}}),
      e2 / e1, fig14));
  return result;
}

}  // namespace mimu::exp
