// Experiment 2 (section 5; Figures 7, 10-12): the IMU against an optical
// motion-capture reference. The simulator records the marker body on the
// node as an OptiTrack would (sim/optical.hpp: its own world frame, a
// marker frame rotated from the sensor's, a clock offset, marker noise,
// occlusions); align.hpp recovers offset and rotations from the data alone;
// the filters are then compared with the aligned reference.
#include <fmt/format.h>

#include <filesystem>
#include <fstream>

#include "common.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/exp/align.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/sim/node_recording.hpp"
#include "mimu/sim/random.hpp"

namespace mimu::exp {

using namespace detail;
using Eigen::Vector3d;
using Eigen::Vector4d;

ExperimentResult run_optical(const ExperimentOptions& opt) {
  ExperimentResult result;
  Output out(opt, "optical", result);
  // As in the paper: a rest, a first set of sudden movements (for the
  // temporal alignment and the hand-eye calibration), then movements of
  // varying speed with rests in between.
  sim::ScenarioConfig c = sim::default_config("handheld");
  c.seed = opt.seed;
  c.duration_s = opt.duration_s > 0 ? opt.duration_s : 90.0;
  c.handheld.sudden_fraction = 0.3;
  const SimRun s = simulate(c);

  sim::Rng rng(opt.seed, 500);
  auto random_rotation = [&rng](double max_angle) {
    Vector3d v(rng.normal(), rng.normal(), rng.normal());
    return math::quat_from_rotation_vector<double>(
        Vector3d(v.normalized() * max_angle * rng.uniform(0.5, 1.0)));
  };
  sim::OpticalParams op;
  op.rate_hz = 120.0;
  op.clock_offset_s = rng.uniform(-1.5, 1.5);
  op.world_from_enu = math::quat_multiply<double>(random_rotation(M_PI), op.world_from_enu);
  op.sensor_from_marker = random_rotation(M_PI);
  const sim::OpticalTrack track =
      sim::simulate_optical(s.scenario.nodes[0], c.duration_s, op, opt.seed);
  AlignOptions ao;
  ao.calibration = s.out.calibration;
  const AlignResult a = estimate_alignment(s.rec, track, ao);
  const double dt_err_ms = (a.time_offset_s - op.clock_offset_s) * 1e3;
  const double x_err =
      math::quat_angle_between<double>(a.sensor_from_marker, op.sensor_from_marker) /
      math::kRadPerDeg;
  const double y_err =
      math::quat_angle_between<double>(a.world_from_enu, op.world_from_enu) / math::kRadPerDeg;
  const io::Recording aligned = aligned_recording(s.rec, track, a);

  // The aligned reference against the truth: what alignment, noise and
  // slerp leave in the reference itself.
  std::vector<double> ref_err;
  std::size_t missing = 0;
  for (std::size_t k = 0; k < aligned.size(); ++k) {
    if (!aligned.ref_quat[k].allFinite()) {
      ++missing;
      continue;
    }
    ref_err.push_back(math::quat_angle_between<double>(aligned.ref_quat[k], s.out.quat[k]) /
                      math::kRadPerDeg);
  }
  nlohmann::ordered_json per;
  const std::vector<std::string> filters = {"ekf2", "robust", "ekf1"};
  std::vector<io::Estimates> ests;
  for (const auto& f : filters) {
    io::Estimates e = run_filter(aligned, s.out.calibration, f);
    const eval::BroadErrors vs_opt = eval::broad_errors(e.quat, aligned.ref_quat, aligned.movement);
    const eval::BroadErrors vs_truth = eval::broad_errors(e.quat, s.out.quat, s.out.movement);
    const eval::Table2 t = eval::table2_bands(e.quat, aligned.ref_quat, s.out.truth_gyr, c.rate_hz);
    per[f] = {
        {"total_rmse_vs_optical_deg", vs_opt.total_rmse_deg},
        {"heading_rmse_vs_optical_deg", vs_opt.heading_rmse_deg},
        {"inclination_rmse_vs_optical_deg", vs_opt.inclination_rmse_deg},
        {"total_rmse_vs_truth_deg", vs_truth.total_rmse_deg},
        {"band95_fast_yaw_pitch_roll_deg", {t.fast.yaw_deg, t.fast.pitch_deg, t.fast.roll_deg}},
        {"band95_slow_yaw_pitch_roll_deg", {t.slow.yaw_deg, t.slow.pitch_deg, t.slow.roll_deg}}};
    ests.push_back(std::move(e));
  }
  auto& fj = result.figures;
  fj["scenario"] = {{"name", "handheld"},
                    {"duration_s", c.duration_s},
                    {"seed", c.seed},
                    {"rate_hz", c.rate_hz},
                    {"sudden_fraction", c.handheld.sudden_fraction},
                    {"sensor", c.sensor.name}};
  fj["optical"] = {{"rate_hz", op.rate_hz},
                   {"frames", track.size()},
                   {"noise_deg", op.noise_rad / math::kRadPerDeg},
                   {"occlusions_per_s", op.occlusions_per_s}};
  fj["alignment"] = {
      {"true_offset_s", op.clock_offset_s},  {"found_offset_s", a.time_offset_s},
      {"offset_error_ms", dt_err_ms},        {"imu_period_ms", 1e3 / c.rate_hz},
      {"correlation", a.correlation},        {"sensor_from_marker_error_deg", x_err},
      {"world_from_enu_error_deg", y_err},   {"rate_residual_dps", a.rate_residual_dps},
      {"rate_samples", a.rate_samples},      {"rest_samples", a.rest_samples},
      {"heading_samples", a.heading_samples}};
  fj["reference_vs_truth"] = {{"rms_deg", rms(ref_err)},
                              {"p95_deg", percentile(ref_err, 0.95)},
                              {"missing_samples", missing}};
  fj["filters"] = per;

  // Files to run the chain by hand: mimu align imu.hdf5 optical.csv ...
  std::string files_note;
  if (!opt.out_dir.empty()) {
    const auto dir = std::filesystem::path(opt.out_dir) / "optical";
    sim::write_simulated_hdf5((dir / "imu.hdf5").string(), s.out);
    write_optical_csv((dir / "optical.csv").string(), track);
    std::ofstream cal(dir / "imu.calibration.json");
    cal << io::calibration_json(s.out.calibration);
    io::write_broad_hdf5((dir / "aligned.hdf5").string(), aligned);
    for (const char* f : {"imu.hdf5", "optical.csv", "imu.calibration.json", "aligned.hdf5"})
      result.files.push_back((dir / f).string());
    files_note = "`imu.hdf5` (+ `imu.calibration.json`), `optical.csv` and `aligned.hdf5`";
  }

  // Figures 10-12: yaw, pitch, roll of EKF#2 and of the optical reference
  // over 70 s of the session (as the paper shows 70 s of its 10 min), with
  // the error beneath (the paper's inset).
  const auto t = seconds(aligned.time_ns);
  const auto e_ref = euler_deg(aligned.ref_quat);
  const auto e_imu = euler_deg(ests[0].quat);
  const double w0 = std::min(c.handheld.initial_rest_s, c.duration_s),
               w1 = std::min(c.duration_s, w0 + 70.0);
  const char* names[] = {"yaw", "pitch", "roll"};
  std::vector<std::string> figs;
  for (int i = 0; i < 3; ++i) {
    std::vector<double> yr(t.size()), yi(t.size()), ye(t.size());
    for (std::size_t k = 0; k < t.size(); ++k) {
      yr[k] = e_ref[k][i];
      yi[k] = e_imu[k][i];
      ye[k] = wrap_angle_deg(yi[k] - yr[k]);
    }
    plot::Figure f;
    f.title = fmt::format("Fig. {}: optical reference and IMU tracking (EKF#2), {} (ZXY)", 10 + i,
                          names[i]);
    plot::Panel p;
    p.title = names[i];
    p.xlabel = "time (s)";
    p.ylabel = "deg";
    p.series.push_back(series("optical (aligned)", t, yr, 5, "#000000", w0, w1));
    plot::Series si = series("IMU, EKF#2", t, yi, 5, filter_color("ekf2"), w0, w1);
    si.line_width = 1;
    p.series.push_back(si);
    plot::Panel pe;
    pe.title = "IMU - optical";
    pe.xlabel = "time (s)";
    pe.ylabel = "error (deg)";
    pe.series.push_back(series("error", t, ye, 5, "#d62728", w0, w1));
    f.panels = {p, pe};
    f.panel_height = 320;
    figs.push_back(out.figure(f, fmt::format("fig{}_{}.png", 10 + i, names[i])));
  }
  // The temporal alignment: correlation against the lag, and the two rate
  // norms around the first sudden movements after the offset is removed.
  plot::Figure fs;
  fs.title = "Temporal alignment by the angular-rate norms";
  plot::Panel pc;
  pc.title =
      fmt::format("correlation of |w| against the clock offset (found {:.4f} s, true {:.4f} s)",
                  a.time_offset_s, op.clock_offset_s);
  pc.xlabel = "optical clock - IMU clock (s)";
  pc.ylabel = "correlation";
  pc.series.push_back(series("corr", a.lag_s, a.lag_correlation, 1, "#1f77b4"));
  plot::Panel pr;
  pr.title = "rate norms after alignment (first movements)";
  pr.xlabel = "IMU time (s)";
  pr.ylabel = "deg/s";
  std::vector<double> wi(t.size());
  for (std::size_t k = 0; k < t.size(); ++k)
    wi[k] = s.out.calibration.gyr.apply(s.rec.gyr[k]).norm() / math::kRadPerDeg;
  const double r0 = c.handheld.initial_rest_s - 0.5, r1 = std::min(c.duration_s, r0 + 8.0);
  pr.series.push_back(series("IMU gyro", t, wi, 1, "#1f77b4", r0, r1));
  std::vector<double> to, wo;
  for (std::size_t k = 0; k + 1 < track.size(); ++k) {
    if (!track.quat[k].allFinite() || !track.quat[k + 1].allFinite()) {
      to.push_back(std::nan(""));
      wo.push_back(std::nan(""));
      continue;
    }
    const double h = static_cast<double>(track.time_ns[k + 1] - track.time_ns[k]) * 1e-9;
    to.push_back(static_cast<double>(track.time_ns[k] + track.time_ns[k + 1]) * 0.5e-9 -
                 a.time_offset_s);
    wo.push_back(math::quat_to_rotation_vector<double>(
                     math::quat_multiply<double>(math::quat_conjugate<double>(track.quat[k]),
                                                 track.quat[k + 1]))
                     .norm() /
                 h / math::kRadPerDeg);
  }
  plot::Series so = series("optical, differentiated", to, wo, 1, "#d62728", r0, r1);
  so.style = "linespoints";
  so.line_width = 1;
  pr.series.push_back(so);
  fs.panels = {pc, pr};
  const std::string figsync = out.figure(fs, "alignment.png");

  out.finish(fmt::format(
      R"(# Experiment 2: IMU against an optical reference (paper section 5, Figures 7, 10-12)

Simulated: a {:g} s `handheld` session (seed {}, {:g} Hz, sensor {}, 30 % sudden
gestures), and what an optical system records of a marker body on the node
(Figure 7): {:g} Hz on its own clock (offset {:.4f} s), in its own world frame
(a y-up room frame turned at random), the marker body turned from the sensor
frame, {:.3f} deg of marker noise per axis and occlusions (NaN frames; {} IMU
samples have no reference).

Alignment (`mimu align`, include/mimu/exp/align.hpp), from the data alone:

| | found | error |
|---|---|---|
| clock offset | {:.5f} s | {:.3f} ms (IMU period {:g} ms) |
| sensor-to-marker rotation | | {:.4f} deg |
| ENU-to-optical-world rotation | | {:.4f} deg |

Rate-norm correlation at the offset: {:.4f}; rate residual after the hand-eye
rotation {:.2f} deg/s rms over {} frames. The aligned reference differs from
the simulator's truth by {:.3f} deg rms ({:.3f} deg at 95 %).

| filter | total RMSE vs optical | heading | inclination | total RMSE vs truth |
|---|---|---|---|---|
{}
- `{}`, `{}`, `{}` (Figures 10-12): yaw, pitch and roll (ZXY) of EKF#2 and of
  the aligned optical reference over 70 s, with their difference beneath.
- `{}`: the correlation of the rate norms against the clock offset (one sharp
  peak), and both rate norms over the first movements once aligned.
- Files: {} (run `mimu align` and `mimu eval` on them by hand).
)",
      c.duration_s, c.seed, c.rate_hz, c.sensor.name, op.rate_hz, op.clock_offset_s,
      op.noise_rad / math::kRadPerDeg, missing, a.time_offset_s, dt_err_ms, 1e3 / c.rate_hz, x_err,
      y_err, a.correlation, a.rate_residual_dps, a.rate_samples, rms(ref_err),
      percentile(ref_err, 0.95),
      [&] {
        std::string rows;
        for (const auto& f : filters)
          rows += fmt::format("| {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} |\n", filter_label(f),
                              per[f]["total_rmse_vs_optical_deg"].get<double>(),
                              per[f]["heading_rmse_vs_optical_deg"].get<double>(),
                              per[f]["inclination_rmse_vs_optical_deg"].get<double>(),
                              per[f]["total_rmse_vs_truth_deg"].get<double>());
        return rows;
      }(),
      figs[0], figs[1], figs[2], figsync,
      files_note.empty() ? "none (no output folder)" : files_note));
  return result;
}

}  // namespace mimu::exp
