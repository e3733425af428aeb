// mimu calibrate accel|gyro|mag: S and b of Eq. 1-3 from calibration
// recordings (paper section 4.2; docs/calibration.md), written as the node's
// calibration JSON and, optionally, its EEPROM image.
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <numbers>

#include "commands.hpp"
#include "mimu/calib/inertial_calibration.hpp"
#include "mimu/calib/magnetometer_calibration.hpp"
#include "mimu/calib/quality_gate.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/math/units.hpp"
#include "mimu/sensor/calibration_image.hpp"

namespace mimu::cli {
namespace {

struct CalibrateArgs {
  std::string sensor, input, output, eeprom, merge, turntable;
  bool bias_only = false, quiet = false, force = false;
  double gravity = 9.81, field_ut = 0, initial_rest_s = 3.0, threshold = 4.0, temperature = 0;
  double max_alignment_deg = 5.0, min_coverage = 0.3;
  std::uint32_t node_id = 0;
  std::string sensor_model, date;
  CLI::Option* node_opt = nullptr;
  CLI::Option* temp_opt = nullptr;
};

std::string today_utc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

/// v with values that print as zero at `digits` decimals made +0 (no "-0.000000").
double tidy(double v, int digits) {
  return std::abs(v) < 0.5 * std::pow(10.0, -digits) ? 0.0 : v;
}

std::string matrix_str(const Eigen::Matrix3d& m) {
  auto e = [&](int r, int c) { return tidy(m(r, c), 6); };
  return fmt::format(
      "[[{:.6f}, {:.6f}, {:.6f}], [{:.6f}, {:.6f}, {:.6f}], [{:.6f}, {:.6f}, {:.6f}]]", e(0, 0),
      e(0, 1), e(0, 2), e(1, 0), e(1, 1), e(1, 2), e(2, 0), e(2, 1), e(2, 2));
}

std::string vec_str(const Eigen::Vector3d& v, int digits) {
  return fmt::format("[{:.{}f}, {:.{}f}, {:.{}f}]", tidy(v[0], digits), digits, tidy(v[1], digits),
                     digits, tidy(v[2], digits), digits);
}

nlohmann::json vec_json(const Eigen::Vector3d& v) {
  return {v[0], v[1], v[2]};
}

void run_calibrate(const CalibrateArgs& a) {
  const io::Recording rec = io::read_recording(a.input);
  const double rate = rec.sampling_rate_hz;
  if (rec.size() == 0) throw std::runtime_error(fmt::format("{}: no samples", a.input));
  sensor::NodeCalibration cal;
  if (!a.merge.empty()) cal = sensor::read_calibration_file(a.merge);
  if (a.node_opt->count() > 0) cal.node_id = a.node_id;
  if (!a.sensor_model.empty()) cal.sensor_model = a.sensor_model;
  cal.date = a.date.empty() ? today_utc() : a.date;
  if (a.temp_opt->count() > 0) {
    cal.temperature_c = a.temperature;
    cal.has_temperature = true;
  }

  const bool tty = !a.quiet && isatty(STDERR_FILENO) != 0;
  calib::LmOptions lm;
  std::string stage;
  if (tty)
    lm.progress = [&stage](int it, double cost) {
      fmt::print(stderr, "\r{}: iteration {}, cost {:.3e}\x1b[K", stage, it, cost);
    };
  auto done = [&] {
    if (tty) fmt::print(stderr, "\r\x1b[K");
  };
  calib::StaticOptions det;
  det.initial_rest_s = a.initial_rest_s;
  det.threshold_factor = a.threshold;
  nlohmann::json report;
  std::vector<std::string> warnings;
  std::vector<std::string> lines;
  calib::SensorClass sensor_class;
  sensor_class.max_alignment_deg = a.max_alignment_deg;
  std::vector<std::string> gate_failures, gate_advice;
  // The gate's verdict goes into the report; failures stop the write unless
  // --force.
  auto gate = [&](const std::string& key, const calib::GateResult& g) {
    report[key]["gate"] = {{"passed", g.passed}, {"failed", g.failed}};
    for (const auto& f : g.failed) gate_failures.push_back(f);
    if (!g.advice.empty()) gate_advice.push_back(g.advice);
  };
  auto units = [&](const std::string& why) {
    if (!why.empty()) throw std::runtime_error(fmt::format("{}: {}", a.input, why));
  };

  auto accel = [&]() {
    calib::AccelCalOptions o;
    o.gravity = a.gravity;
    o.detection = det;
    o.lm = lm;
    stage = "accelerometer fit";
    units(calib::check_units_accel(rec.acc, a.gravity));
    units(calib::check_units_gyro(rec.gyr));
    const calib::AccelCalResult r = calib::calibrate_accelerometer(rec.acc, rec.gyr, rate, o);
    done();
    cal.acc = r.calibration;
    for (const auto& w : r.warnings) warnings.push_back("accelerometer: " + w);
    lines.push_back(fmt::format(
        "accelerometer: {} static poses; |a| - g RMS {:.4f} m/s^2 raw, {:.5f} m/s^2 calibrated",
        r.poses.size(), r.rms_before, r.rms_after));
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format("  b = {} +- [{:.1e}, {:.1e}, {:.1e}] m/s^2",
                                vec_str(r.calibration.bias(), 5), r.bias_sigma[0], r.bias_sigma[1],
                                r.bias_sigma[2]));
    lines.push_back(fmt::format(
        "  held out (leave one pose out): |a| - g RMS {:.5f} m/s^2; noise floor {:.5f} m/s^2",
        r.rms_heldout, r.noise_floor));
    report["acc"] = {
        {"method", "multi-position, gravity norm"}, {"poses", r.poses.size()},
        {"rms_before_m_s2", r.rms_before},          {"rms_after_m_s2", r.rms_after},
        {"rms_heldout_m_s2", r.rms_heldout},        {"noise_floor_m_s2", r.noise_floor},
        {"residuals_m_s2", r.residual_after},       {"bias_sigma_m_s2", vec_json(r.bias_sigma)},
        {"scale_sigma", vec_json(r.scale_sigma)},   {"warnings", r.warnings}};
    gate("acc", calib::gate_accelerometer(r, sensor_class));
  };

  if (a.sensor == "accel") {
    accel();
  } else if (a.sensor == "gyro") {
    units(calib::check_units_gyro(rec.gyr));
    units(calib::check_units_accel(rec.acc, a.gravity));
    calib::GyroCalResult r;
    std::string method;
    if (!a.turntable.empty()) {
      method = "turn-table";
      r = calib::calibrate_gyroscope_turntable(rec.gyr, rate,
                                               calib::read_turntable_json(a.turntable));
    } else if (a.bias_only) {
      method = "static bias over the initial rest of";
      const auto n = static_cast<std::size_t>(std::round(a.initial_rest_s * rate));
      if (n < 2 || n > rec.size())
        throw std::runtime_error(
            fmt::format("{}: shorter than the {:g} s initial rest", a.input, a.initial_rest_s));
      // The claimed rest must be still (the detector refuses motion in it).
      (void)calib::detect_static(rec.acc, rec.gyr, rate, det);
      Eigen::Vector3d sigma;
      const Eigen::Vector3d b = calib::static_gyro_bias(rec.gyr, {0, n}, &sigma);
      // At rest Eq. 1 reads raw = b: the bias needs no S, so S is kept.
      r.calibration = sensor::AxisCalibration(cal.gyr.scale_misalignment(), b);
      r.bias_sigma = sigma;
      r.bias_only = true;
    } else {
      method = "multi-position (Tedaldi et al. 2014)";
      if (cal.acc.is_identity()) {
        lines.push_back(
            "gyroscope: no accelerometer calibration given (--merge); calibrating it from this "
            "recording first");
        accel();
      }
      const calib::StaticDetection d = calib::detect_static(rec.acc, rec.gyr, rate, det);
      stage = "gyroscope fit";
      r = calib::calibrate_gyroscope_poses(rec.gyr, rec.acc, rate, cal.acc, d.intervals, lm);
      done();
    }
    cal.gyr = r.calibration;
    for (const auto& w : r.warnings) warnings.push_back("gyroscope: " + w);
    const char* unit = a.turntable.empty() ? "deg per motion" : "deg/s per step";
    if (r.bias_only) {
      lines.push_back(fmt::format("gyroscope ({} {:g} s; S kept)", method, a.initial_rest_s));
    } else {
      lines.push_back(fmt::format("gyroscope ({}): residual RMS {:.3f} before, {:.4f} after ({})",
                                  method, r.rms_before, r.rms_after, unit));
      lines.push_back(fmt::format("  held out: residual RMS {:.4f}; noise floor {:.4f} ({})",
                                  r.rms_heldout, r.noise_floor, unit));
    }
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format(
        "  b = {} +- [{:.1e}, {:.1e}, {:.1e}] deg/s",
        vec_str(r.calibration.bias() / math::kRadPerDeg, 4), r.bias_sigma[0] / math::kRadPerDeg,
        r.bias_sigma[1] / math::kRadPerDeg, r.bias_sigma[2] / math::kRadPerDeg));
    report["gyr"] = {
        {"method", method}, {"bias_sigma_rad_s", vec_json(r.bias_sigma)}, {"warnings", r.warnings}};
    if (!r.bias_only) {
      report["gyr"]["rms_before"] = r.rms_before;
      report["gyr"]["rms_after"] = r.rms_after;
      report["gyr"]["rms_heldout"] = r.rms_heldout;
      report["gyr"]["noise_floor"] = r.noise_floor;
      report["gyr"]["residuals"] = r.residual_after;
    }
    gate("gyr", calib::gate_gyroscope(r, sensor_class));
  } else {
    if (cal.acc.is_identity())
      warnings.push_back(
          "magnetometer: no accelerometer calibration given (--merge): aligning to the raw "
          "accelerometer axes");
    units(calib::check_units_mag(rec.mag));
    calib::MagCalOptions o;
    o.field_ut = a.field_ut;
    o.detection = det;
    o.lm = lm;
    o.gyr_cal = cal.gyr;
    o.min_coverage = a.min_coverage;
    stage = "magnetometer fit";
    const calib::MagCalResult r =
        calib::calibrate_magnetometer(rec.mag, rec.acc, rec.gyr, rate, cal.acc, o);
    done();
    cal.mag = r.calibration;
    for (const auto& w : r.warnings) warnings.push_back("magnetometer: " + w);
    lines.push_back(fmt::format(
        "magnetometer: {} samples, {} static poses, {} sweep windows; coverage {:.0f} % of the "
        "sphere; field norm {:.2f} +- {:.2f} uT (range {:.2f}) raw, {:.2f} +- {:.3f} uT (range "
        "{:.3f}) calibrated",
        r.samples, r.poses, r.windows, 100 * r.coverage, r.before.mean, r.before.std,
        r.before.max - r.before.min, r.after.mean, r.after.std, r.after.max - r.after.min));
    lines.push_back(fmt::format(
        "  held out (alternate 5 s blocks): norm RMS {:.3f} uT; noise {:.3f} uT per reading",
        r.heldout_norm_std_ut, r.noise_ut));
    lines.push_back(fmt::format(
        "  dip {:.2f} deg (scatter {:.3f} deg before alignment, {:.3f} after); alignment "
        "rotation {:.3f} deg from the {}",
        r.dip_deg, r.dip_std_before_deg, r.dip_std_after_deg, r.alignment_angle_deg,
        r.alignment_method));
    if (r.gyro_residual_deg > 0)
      lines.push_back(fmt::format(
          "  gyro cross-check: magnetometer-to-gyro rotation {:.3f} deg, {:.3f} deg from the "
          "accelerometer alignment, residual {:.3f} deg per 0.5 s",
          r.gyro_alignment_angle_deg, r.gyro_vs_accel_deg, r.gyro_residual_deg));
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format("  b = {} uT", vec_str(r.calibration.bias(), 3)));
    nlohmann::json segs = nlohmann::json::array();
    for (const auto& sg : r.segments)
      segs.push_back({{"t_start_s", sg.t_start_s},
                      {"t_end_s", sg.t_end_s},
                      {"norm_ut", sg.norm_ut},
                      {"dip_deg", sg.dip_deg}});
    report["mag"] = {{"method", "ellipsoid fit (Vasconcelos et al. 2011), constant-dip alignment"},
                     {"alignment_from", r.alignment_method},
                     {"samples", r.samples},
                     {"poses", r.poses},
                     {"windows", r.windows},
                     {"coverage", r.coverage},
                     {"heldout_norm_rms_ut", r.heldout_norm_std_ut},
                     {"noise_ut", r.noise_ut},
                     {"segments", segs},
                     {"gyro_vs_accel_deg", r.gyro_vs_accel_deg},
                     {"field_ut", r.field_ut},
                     {"norm_before_ut",
                      {{"mean", r.before.mean},
                       {"std", r.before.std},
                       {"min", r.before.min},
                       {"max", r.before.max}}},
                     {"norm_after_ut",
                      {{"mean", r.after.mean},
                       {"std", r.after.std},
                       {"min", r.after.min},
                       {"max", r.after.max}}},
                     {"dip_deg", r.dip_deg},
                     {"dip_std_before_deg", r.dip_std_before_deg},
                     {"dip_std_after_deg", r.dip_std_after_deg},
                     {"alignment_angle_deg", r.alignment_angle_deg},
                     {"warnings", r.warnings}};
    gate("mag", calib::gate_magnetometer(r, sensor_class));
  }

  for (const auto& w : warnings) fmt::print(stderr, "mimu: warning: {}\n", w);
  if (!gate_failures.empty()) {
    std::string msg;
    for (const auto& f : gate_failures) msg += "\n  failed: " + f;
    std::string advice;
    for (const auto& ad : gate_advice) advice += "\n  record instead: " + ad;
    if (!a.force)
      throw std::runtime_error(fmt::format(
          "{}: calibration refused by the quality gate, {} not written:{}{}\n  (--force writes "
          "it anyway, marked as forced)",
          a.input, a.output, msg, advice));
    fmt::print(stderr,
               "mimu: warning: writing a calibration that failed the quality gate "
               "(--force):{}\n",
               msg);
    report["forced"] = true;
    report["gate_failures"] = gate_failures;
  }

  sensor::write_calibration_json(a.output, cal);
  // The fit report rides along under "report" (readers ignore it): keeps the
  // file the calibration record and says where it came from.
  nlohmann::json j = read_json_file(a.output);
  if (!a.merge.empty()) {
    std::ifstream old(a.merge);
    nlohmann::json prev = nlohmann::json::parse(old, nullptr, false);
    if (prev.is_object() && prev.contains("report") && prev.at("report").is_object())
      for (auto& [k, v] : prev.at("report").items())
        if (!report.contains(k)) report[k] = v;
  }
  report[a.sensor == "accel" ? "acc_source" : (a.sensor == "gyro" ? "gyr_source" : "mag_source")] =
      a.input;
  j["report"] = report;
  {
    std::ofstream out(a.output);
    out << j.dump(2) << "\n";
    if (!out) throw std::runtime_error(fmt::format("{}: write failed", a.output));
  }
  if (!a.eeprom.empty()) sensor::write_calibration_image(a.eeprom, cal);
  if (!a.quiet) {
    for (const auto& l : lines) fmt::print("{}\n", l);
    fmt::print(
        "wrote {}{}\n", a.output,
        a.eeprom.empty() ? "" : fmt::format(" and {} ({} bytes)", a.eeprom, sensor::kImageSize));
  }
}

}  // namespace

void add_calibrate_command(CLI::App& app) {
  auto a = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "Estimate a node's sensor calibration, S and b (docs/calibration.md)");
  cmd->add_option("sensor", a->sensor, "accel, gyro or mag")
      ->required()
      ->check(CLI::IsMember({"accel", "gyro", "mag"}));
  cmd->add_option("input", a->input, "Calibration recording (.hdf5 or .csv)")->required();
  cmd->add_option("-o,--output", a->output, "Calibration JSON to write")->required();
  cmd->add_option("--eeprom", a->eeprom, "Also write the node's EEPROM image (.bin, 210 bytes)");
  cmd->add_option("--merge", a->merge,
                  "Start from this calibration (JSON or image) and replace only this sensor; the "
                  "gyroscope and magnetometer use its accelerometer calibration");
  cmd->add_option("--turntable", a->turntable,
                  "gyro: turn-table steps JSON {\"steps\": [{t_start_s, t_end_s, rate_dps}]}");
  cmd->add_flag("--bias-only", a->bias_only, "gyro: only the static bias from the initial rest");
  cmd->add_option("--gravity", a->gravity, "Local gravity, m/s^2")->capture_default_str();
  cmd->add_option("--field-ut", a->field_ut,
                  "mag: local field norm, uT (default: keep the ellipsoid's volume)");
  cmd->add_option("--initial-rest", a->initial_rest_s,
                  "The recording starts still for this long, s (sets the static threshold and "
                  "the gyro bias; refused if the node moves within it)")
      ->capture_default_str();
  cmd->add_option("--threshold", a->threshold,
                  "Static-pose detection: a sample is still when the accelerometer's spread over "
                  "0.5 s (sqrt of the summed axis variances) is below THRESHOLD times its value "
                  "over the initial rest (and the gyro within 1 deg/s of the rest's rate). Raise "
                  "it if still poses are missed, lower it if motion is taken for poses")
      ->capture_default_str();
  cmd->add_flag("--force", a->force,
                "Write the calibration even when it fails the quality gate (marked \"forced\" in "
                "the file's report)");
  cmd->add_option("--max-alignment", a->max_alignment_deg,
                  "mag: largest magnetometer-to-accelerometer rotation the gate accepts, deg")
      ->capture_default_str();
  cmd->add_option("--min-coverage", a->min_coverage,
                  "mag: share of the sphere the sweep must visit (200 equal-area cells)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  a->node_opt = cmd->add_option("--node-id", a->node_id, "Node id to record");
  cmd->add_option("--sensor-model", a->sensor_model, "Sensor model to record");
  cmd->add_option("--date", a->date, "Date to record (default: now, UTC)");
  a->temp_opt = cmd->add_option("--temperature", a->temperature, "Temperature to record, deg C");
  cmd->add_flag("-q,--quiet", a->quiet, "Print only warnings");
  cmd->callback([a] { run_calibrate(*a); });
}

}  // namespace mimu::cli
