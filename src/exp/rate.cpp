// Experiment 1 (section 5; Figures 8 and 9): the same motion sampled at
// 1 kHz and at 100 Hz. What 100 Hz loses in the accelerometer (Figure 8), and
// what first-order gyro integration (Eq. 8: q_k = q_{k-1} (x) exp(w_bar dt / 2)
// with w_bar the mean of two consecutive readings, the constant-angular-
// acceleration model) loses at 100 Hz during fast motion (Figure 9 and its
// discussion in section 6.1).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::exp {
namespace {

using namespace detail;
using Eigen::Vector3d;
using Eigen::Vector4d;

constexpr double kFastDps = 200.0;  // a gesture whose peak rate exceeds this is "fast"
constexpr double kLandingS = 0.06;  // the landing's ringing lasts ~12 rise times of 4 ms

struct Calibrated {
  std::vector<double> t;
  std::vector<Vector3d> gyr, acc;
};

Calibrated calibrated(const SimRun& s) {
  Calibrated c;
  c.t = seconds(s.out.time_ns);
  c.gyr.resize(s.out.gyr.size());
  c.acc.resize(s.out.acc.size());
  for (std::size_t i = 0; i < c.gyr.size(); ++i) {
    c.gyr[i] = s.out.calibration.gyr.apply(s.out.gyr[i]);
    c.acc[i] = s.out.calibration.acc.apply(s.out.acc[i]);
  }
  return c;
}

/// Gyro-only strapdown integration (Eq. 8) over samples [k0, k1], from the
/// true orientation at k0. err[k] is the angle to the truth (deg).
std::vector<double> integrate(const SimRun& s, const Calibrated& c, std::size_t k0,
                              std::size_t k1) {
  std::vector<double> err(k1 - k0 + 1, 0.0);
  Vector4d q = s.out.quat[k0];
  for (std::size_t k = k0 + 1; k <= k1; ++k) {
    const double dt = c.t[k] - c.t[k - 1];
    const Vector3d w_bar = 0.5 * (c.gyr[k] + c.gyr[k - 1]);
    q = math::quat_normalized<double>(math::quat_multiply<double>(
        q, math::quat_from_rotation_vector<double>(Vector3d(w_bar * dt))));
    err[k - k0] = math::quat_angle_between<double>(q, s.out.quat[k]) / math::kRadPerDeg;
  }
  return err;
}

std::size_t index_at(double t, double rate, std::size_t n, bool up) {
  const double k = up ? std::ceil(t * rate - 1e-9) : std::floor(t * rate + 1e-9);
  return std::min(n - 1, static_cast<std::size_t>(std::max(0.0, k)));
}

}  // namespace

ExperimentResult run_rate(const ExperimentOptions& opt) {
  ExperimentResult result;
  Output out(opt, "rate", result);
  sim::ScenarioConfig c = sim::default_config("sudden");
  c.seed = opt.seed;
  c.duration_s = opt.duration_s > 0 ? opt.duration_s : 60.0;
  c.handheld.sudden_fraction = 0.5;  // fast and normal gestures, as in the paper's session
  c.rate_hz = 1000.0;
  c.mag_rate_hz = 500.0;
  const SimRun hi = simulate(c);
  c.rate_hz = 100.0;
  c.mag_rate_hz = 100.0;
  const SimRun lo = simulate(c);  // same seed and duration: the same motion
  const Calibrated ch = calibrated(hi), cl = calibrated(lo);

  const auto hand = std::dynamic_pointer_cast<const sim::HandheldMotion>(hi.scenario.nodes[0].body);
  if (!hand) throw std::logic_error("rate experiment: the sudden scenario is not hand-held");

  // Per gesture: peak true rate, and the largest integration error inside
  // it at each rate, each integration starting from the truth at the
  // gesture's first sample.
  nlohmann::ordered_json gestures = nlohmann::ordered_json::array();
  std::vector<double> peak_dps, err_hi, err_lo, fast_hi, fast_lo, acc_peak_hi, acc_peak_lo,
      recon_err;
  const double g = c.gravity;
  double fastest = 0;
  const sim::HandheldMotion::Segment* fastest_seg = nullptr;
  for (const auto& seg : hand->schedule()) {
    if (seg.from == seg.to || seg.t0 + seg.duration > c.duration_s - 0.05) continue;
    const std::size_t h0 = index_at(seg.t0, 1000.0, ch.t.size(), false);
    const std::size_t h1 = index_at(seg.t0 + seg.duration, 1000.0, ch.t.size(), true);
    const std::size_t l0 = index_at(seg.t0, 100.0, cl.t.size(), false);
    const std::size_t l1 = index_at(seg.t0 + seg.duration, 100.0, cl.t.size(), true);
    // The accelerometer window also holds the landing after the gesture (a
    // sudden gesture ends in an impact, sim::HandheldParams::impact_acc_m_s2).
    const std::size_t ha1 = index_at(seg.t0 + seg.duration + kLandingS, 1000.0, ch.t.size(), true);
    const std::size_t la1 = index_at(seg.t0 + seg.duration + kLandingS, 100.0, cl.t.size(), true);
    double peak = 0, ap_hi = 0, ap_lo = 0;
    for (std::size_t k = h0; k <= h1; ++k)
      peak = std::max(peak, hi.out.truth_gyr[k].norm() / math::kRadPerDeg);
    for (std::size_t k = h0; k <= ha1; ++k) ap_hi = std::max(ap_hi, std::abs(ch.acc[k].norm() - g));
    for (std::size_t k = l0; k <= la1; ++k) ap_lo = std::max(ap_lo, std::abs(cl.acc[k].norm() - g));
    const auto eh = integrate(hi, ch, h0, h1);
    const auto el = integrate(lo, cl, l0, l1);
    const double mh = *std::max_element(eh.begin(), eh.end());
    const double ml = *std::max_element(el.begin(), el.end());
    // What a 100 Hz accelerometer misses: the 1 kHz signal minus the 100 Hz
    // one interpolated linearly back onto the 1 kHz times.
    std::vector<double> d;
    for (std::size_t k = h0; k <= ha1; ++k) {
      const double tl = ch.t[k] * 100.0;
      const auto j = std::min(cl.t.size() - 2, static_cast<std::size_t>(tl));
      const double u = std::clamp(tl - static_cast<double>(j), 0.0, 1.0);
      d.push_back((ch.acc[k] - ((1 - u) * cl.acc[j] + u * cl.acc[j + 1])).norm());
    }
    const bool fast = peak > kFastDps;
    gestures.push_back({{"t0_s", seg.t0},
                        {"duration_s", seg.duration},
                        {"peak_rate_dps", peak},
                        {"fast", fast},
                        {"integration_error_1khz_deg", mh},
                        {"integration_error_100hz_deg", ml},
                        {"peak_acc_1khz_m_s2", ap_hi},
                        {"peak_acc_100hz_m_s2", ap_lo},
                        {"acc_missed_rms_m_s2", rms(d)}});
    peak_dps.push_back(peak);
    err_hi.push_back(mh);
    err_lo.push_back(ml);
    if (fast) {
      fast_hi.push_back(mh);
      fast_lo.push_back(ml);
      acc_peak_hi.push_back(ap_hi);
      acc_peak_lo.push_back(ap_lo);
      recon_err.push_back(rms(d));
    }
    if (peak > fastest) {
      fastest = peak;
      fastest_seg = &seg;
    }
  }
  if (fast_hi.empty())
    throw std::runtime_error("rate experiment: no fast gesture in the session (too short?)");
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  std::size_t wins = 0;
  for (std::size_t i = 0; i < fast_hi.size(); ++i) wins += fast_hi[i] < fast_lo[i] ? 1 : 0;

  // The whole session integrated once from the end of the initial rest:
  // the error is cumulative (section 6.1).
  const std::size_t hs = index_at(c.handheld.initial_rest_s, 1000.0, ch.t.size(), false);
  const std::size_t ls = index_at(c.handheld.initial_rest_s, 100.0, cl.t.size(), false);
  const auto cum_hi = integrate(hi, ch, hs, ch.t.size() - 1);
  const auto cum_lo = integrate(lo, cl, ls, cl.t.size() - 1);

  auto& f = result.figures;
  f["scenario"] = {{"name", "sudden"},        {"duration_s", c.duration_s},
                   {"seed", c.seed},          {"sudden_fraction", c.handheld.sudden_fraction},
                   {"rates_hz", {1000, 100}}, {"sensor", c.sensor.name}};
  f["fast_threshold_dps"] = kFastDps;
  f["fast_gestures"] = fast_hi.size();
  f["fast_mean_integration_error_1khz_deg"] = mean(fast_hi);
  f["fast_mean_integration_error_100hz_deg"] = mean(fast_lo);
  f["fast_median_integration_error_1khz_deg"] = percentile(fast_hi, 0.5);
  f["fast_median_integration_error_100hz_deg"] = percentile(fast_lo, 0.5);
  f["fast_gestures_where_1khz_is_better"] = wins;
  f["fast_mean_peak_acc_1khz_m_s2"] = mean(acc_peak_hi);
  f["fast_mean_peak_acc_100hz_m_s2"] = mean(acc_peak_lo);
  f["fast_mean_acc_missed_at_100hz_rms_m_s2"] = mean(recon_err);
  f["session_integration_error_end_1khz_deg"] = cum_hi.back();
  f["session_integration_error_end_100hz_deg"] = cum_lo.back();
  f["gestures"] = gestures;

  // Figures 8 and 9: the fastest gesture at both rates.
  const double w0 = fastest_seg->t0 - 0.05, w1 = fastest_seg->t0 + fastest_seg->duration + 0.1;
  auto axis_of_largest = [&](const std::vector<Vector3d>& v) {
    Vector3d lo_v = Vector3d::Constant(1e300), hi_v = Vector3d::Constant(-1e300);
    for (std::size_t k = 0; k < v.size(); ++k)
      if (ch.t[k] >= w0 && ch.t[k] <= w1) {
        lo_v = lo_v.cwiseMin(v[k]);
        hi_v = hi_v.cwiseMax(v[k]);
      }
    Eigen::Index i;
    (hi_v - lo_v).maxCoeff(&i);
    return static_cast<int>(i);
  };
  auto comp = [](const std::vector<Vector3d>& v, int i, double scale) {
    std::vector<double> y(v.size());
    for (std::size_t k = 0; k < v.size(); ++k) y[k] = i < 0 ? v[k].norm() * scale : v[k][i] * scale;
    return y;
  };
  const char* axes = "xyz";
  auto two_rates = [&](const std::string& title, const std::vector<Vector3d>& vh,
                       const std::vector<Vector3d>& vl, int axis, double scale,
                       const std::string& ylabel, double lo_t = -1, double hi_t = -1) {
    if (lo_t < 0) lo_t = w0;
    if (hi_t < 0) hi_t = w1;
    plot::Panel p;
    p.title = title;
    p.xlabel = "time (s)";
    p.ylabel = ylabel;
    p.series.push_back(series("1000 Hz", ch.t, comp(vh, axis, scale), 1, "#1f77b4", lo_t, hi_t));
    plot::Series s = series("100 Hz", cl.t, comp(vl, axis, scale), 1, "#d62728", lo_t, hi_t);
    s.style = "linespoints";
    p.series.push_back(s);
    return p;
  };
  const int ax_acc = axis_of_largest(ch.acc), ax_gyr = axis_of_largest(ch.gyr);
  plot::Figure f8;
  f8.title = fmt::format(
      "Fig. 8: accelerometer at 1000 Hz and 100 Hz, fastest gesture ({:.0f} deg/s)", fastest);
  f8.panels.push_back(two_rates("specific force norm |f|", ch.acc, cl.acc, -1, 1.0, "m/s^2"));
  f8.panels.push_back(two_rates(fmt::format("accelerometer {} axis", axes[ax_acc]), ch.acc, cl.acc,
                                ax_acc, 1.0, "m/s^2"));
  // The landing, zoomed: a ringing of a few ms period that 100 Hz aliases.
  const double land = fastest_seg->t0 + fastest_seg->duration;
  f8.panels.push_back(two_rates(
      fmt::format("landing at the end of the gesture, zoomed: accelerometer {} axis", axes[ax_acc]),
      ch.acc, cl.acc, ax_acc, 1.0, "m/s^2", land - 0.015, land + kLandingS));
  const std::string fig8 = out.figure(f8, "fig08_accelerometer.png");
  // Fig. 9's point (section 6.1): at 100 Hz the rate looks like a fair
  // sampling of the 1 kHz trajectory, but the first-order integration of
  // Eq. 10 assumes the angular acceleration constant over a sample interval,
  // and within one 10 ms interval of a fast gesture it is not. The figure
  // shows the gesture, then 60 ms around its largest angular acceleration:
  // the rate, and the angular acceleration at 1 kHz against the one constant
  // value per 100 Hz interval that the integration assumes.
  std::vector<double> acc_hi(ch.t.size(), std::nan(""));
  for (std::size_t k = 1; k + 1 < ch.t.size(); ++k)
    acc_hi[k] = (ch.gyr[k + 1][ax_gyr] - ch.gyr[k - 1][ax_gyr]) / (ch.t[k + 1] - ch.t[k - 1]) /
                math::kRadPerDeg;
  double peak_t = w0, peak_acc = 0;
  for (std::size_t k = 0; k < ch.t.size(); ++k)
    if (ch.t[k] >= w0 && ch.t[k] <= w1 && std::abs(acc_hi[k]) > peak_acc) {
      peak_acc = std::abs(acc_hi[k]);
      peak_t = ch.t[k];
    }
  const double z0 = peak_t - 0.03, z1 = peak_t + 0.03;
  plot::Series acc_lo;  // one constant value per 100 Hz interval (steps)
  acc_lo.label = "100 Hz: constant per interval";
  acc_lo.color = "#d62728";
  acc_lo.style = "steps";
  for (std::size_t k = 0; k + 1 < cl.t.size(); ++k) {
    if (cl.t[k + 1] < z0 || cl.t[k] > z1) continue;
    acc_lo.x.push_back(cl.t[k]);
    acc_lo.y.push_back((cl.gyr[k + 1][ax_gyr] - cl.gyr[k][ax_gyr]) / (cl.t[k + 1] - cl.t[k]) /
                       math::kRadPerDeg);
  }
  if (!acc_lo.x.empty()) {  // close the last step
    acc_lo.x.push_back(acc_lo.x.back() + (cl.t[1] - cl.t[0]));
    acc_lo.y.push_back(acc_lo.y.back());
  }
  plot::Figure f9;
  f9.title = fmt::format(
      "Fig. 9: rate gyro at 1000 Hz and 100 Hz, fastest gesture ({:.0f} deg/s): the angular "
      "acceleration is not constant between 100 Hz samples",
      fastest);
  plot::Panel whole = two_rates(fmt::format("gyro {} axis, whole gesture", axes[ax_gyr]), ch.gyr,
                                cl.gyr, ax_gyr, 1.0 / math::kRadPerDeg, "deg/s");
  whole.spans.push_back({z0, z1, "zoomed below", "#fde0a8"});
  f9.panels.push_back(whole);
  plot::Panel zoom = two_rates(
      fmt::format("gyro {} axis, 60 ms around the largest angular acceleration", axes[ax_gyr]),
      ch.gyr, cl.gyr, ax_gyr, 1.0 / math::kRadPerDeg, "deg/s", z0, z1);
  zoom.x_min = z0;
  zoom.x_max = z1;
  f9.panels.push_back(zoom);
  plot::Panel pa;
  pa.x_min = z0;
  pa.x_max = z1;
  pa.title = "angular acceleration about that axis";
  pa.xlabel = "time (s)";
  pa.ylabel = "deg/s^2";
  pa.series.push_back(series("1000 Hz", ch.t, acc_hi, 1, "#1f77b4", z0, z1));
  pa.series.push_back(acc_lo);
  f9.panels.push_back(pa);
  const std::string fig9 = out.figure(f9, "fig09_gyro.png");

  plot::Figure fi;
  fi.title = "Gyro-only integration (Eq. 8) at 1000 Hz and 100 Hz";
  plot::Panel pg;
  pg.title = "largest error inside each gesture, integration started from the truth at its start";
  pg.xlabel = "peak rate of the gesture (deg/s)";
  pg.ylabel = "error (deg)";
  pg.log_y = true;
  plot::Series sh = series("1000 Hz", peak_dps, err_hi, 1, "#1f77b4");
  sh.style = "points";
  plot::Series sl = series("100 Hz", peak_dps, err_lo, 1, "#d62728");
  sl.style = "points";
  pg.series = {sh, sl};
  plot::Panel pc;
  pc.title = "the whole session integrated once from the end of the initial rest (cumulative)";
  pc.xlabel = "time (s)";
  pc.ylabel = "error (deg)";
  pc.series.push_back(series(
      "1000 Hz", std::vector<double>(ch.t.begin() + static_cast<std::ptrdiff_t>(hs), ch.t.end()),
      cum_hi, 10, "#1f77b4"));
  pc.series.push_back(series(
      "100 Hz", std::vector<double>(cl.t.begin() + static_cast<std::ptrdiff_t>(ls), cl.t.end()),
      cum_lo, 1, "#d62728"));
  plot::Panel pw;
  pw.title = "true rate norm";
  pw.xlabel = "time (s)";
  pw.ylabel = "deg/s";
  std::vector<double> wn(ch.t.size());
  for (std::size_t k = 0; k < wn.size(); ++k) wn[k] = hi.out.truth_gyr[k].norm() / math::kRadPerDeg;
  pw.series.push_back(series("|w| truth", ch.t, wn, 5, "#000000"));
  fi.panels = {pg, pc, pw};
  const std::string figi = out.figure(fi, "integration_error.png");

  out.finish(fmt::format(
      R"(# Experiment 1: 1 kHz against 100 Hz sampling (paper section 5, Figures 8-9)

Simulated: the `sudden` hand-held scenario ({:g} s, seed {}, sensor {}; half of the
gestures sudden, up to ~1500 deg/s), sampled once at 1000 Hz and once at 100 Hz
(same motion, same seed). Gyro and accelerometer calibrated with the node's
calibration (Eq. 4-5).

| | 1000 Hz | 100 Hz |
|---|---|---|
| fast gestures (peak > {:g} deg/s) | {} | {} |
| mean largest integration error in a fast gesture (deg) | {:.4f} | {:.4f} |
| median (deg) | {:.4f} | {:.4f} |
| mean peak of abs(abs(f) - g) in fast gestures (m/s^2) | {:.2f} | {:.2f} |
| whole session integrated once, error at the end (deg) | {:.3f} | {:.3f} |

1 kHz integrates with the smaller error in {} of {} fast gestures. The 100 Hz
accelerometer, interpolated back onto the 1 kHz times, misses {:.2f} m/s^2 rms of
the 1 kHz signal in fast gestures.

- `{}` (Figure 8): specific-force norm and the most active accelerometer axis
  during the fastest gesture ({:.0f} deg/s peak) at both rates, and the
  landing that ends it zoomed in: the platform set down hard rings for a few
  tens of ms; the 1 kHz trace resolves the ringing, the 100 Hz samples
  (points) catch one or two arbitrary phases of it (aliasing) and miss its
  peaks.
- `{}` (Figure 9): gyro axis and rate norm in the same window: 100 Hz looks
  like a fair sampling of the trajectory, but the rate is far from linear
  between two 100 Hz samples (the constant-angular-acceleration assumption of
  Eq. 8 fails).
- `{}`: top, the largest gyro-only integration error (Eq. 8, started from the
  truth at each gesture's start) per gesture against its peak rate: the 100 Hz
  error grows with the rate and stays far above 1 kHz; middle, the whole
  session integrated once (cumulative error, section 6.1); bottom, the true
  rate norm.
- `figures.json`: the numbers above and every gesture's.
)",
      c.duration_s, c.seed, c.sensor.name, kFastDps, fast_hi.size(), fast_lo.size(), mean(fast_hi),
      mean(fast_lo), percentile(fast_hi, 0.5), percentile(fast_lo, 0.5), mean(acc_peak_hi),
      mean(acc_peak_lo), cum_hi.back(), cum_lo.back(), wins, fast_hi.size(), mean(recon_err), fig8,
      fastest, fig9, figi));
  return result;
}

}  // namespace mimu::exp
