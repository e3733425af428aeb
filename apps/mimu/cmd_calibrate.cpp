// mimu calibrate accel|gyro|mag: S and b of Eq. 1-3 from calibration
// recordings (paper section 4.2; docs/calibration.md), written as the node's
// calibration JSON and, optionally, its EEPROM image.
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <numbers>

#include "commands.hpp"
#include "mimu/calib/inertial_calibration.hpp"
#include "mimu/calib/magnetometer_calibration.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/sensor/calibration_image.hpp"

namespace mimu::cli {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct CalibrateArgs {
  std::string sensor, input, output, eeprom, merge, turntable;
  bool bias_only = false, quiet = false;
  double gravity = 9.81, field_ut = 0, initial_rest_s = 3.0, threshold = 4.0, temperature = 0;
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

std::string matrix_str(const Eigen::Matrix3d& m) {
  return fmt::format(
      "[[{:.6f}, {:.6f}, {:.6f}], [{:.6f}, {:.6f}, {:.6f}], [{:.6f}, {:.6f}, {:.6f}]]", m(0, 0),
      m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2));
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

  auto accel = [&]() {
    calib::AccelCalOptions o;
    o.gravity = a.gravity;
    o.detection = det;
    o.lm = lm;
    stage = "accelerometer fit";
    const calib::AccelCalResult r = calib::calibrate_accelerometer(rec.acc, rec.gyr, rate, o);
    done();
    cal.acc = r.calibration;
    for (const auto& w : r.warnings) warnings.push_back("accelerometer: " + w);
    lines.push_back(fmt::format(
        "accelerometer: {} static poses; |a| - g RMS {:.4f} m/s^2 raw, {:.5f} m/s^2 calibrated",
        r.poses.size(), r.rms_before, r.rms_after));
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format("  b = [{:.5f}, {:.5f}, {:.5f}] +- [{:.1e}, {:.1e}, {:.1e}] m/s^2",
                                r.calibration.bias()[0], r.calibration.bias()[1],
                                r.calibration.bias()[2], r.bias_sigma[0], r.bias_sigma[1],
                                r.bias_sigma[2]));
    report["acc"] = {
        {"method", "multi-position, gravity norm"}, {"poses", r.poses.size()},
        {"rms_before_m_s2", r.rms_before},          {"rms_after_m_s2", r.rms_after},
        {"residuals_m_s2", r.residual_after},       {"bias_sigma_m_s2", vec_json(r.bias_sigma)},
        {"scale_sigma", vec_json(r.scale_sigma)},   {"warnings", r.warnings}};
  };

  if (a.sensor == "accel") {
    accel();
  } else if (a.sensor == "gyro") {
    calib::GyroCalResult r;
    std::string method;
    if (!a.turntable.empty()) {
      method = "turn-table";
      r = calib::calibrate_gyroscope_turntable(rec.gyr, rate,
                                               calib::read_turntable_json(a.turntable));
    } else if (a.bias_only) {
      method = "static bias (initial rest)";
      const auto n = static_cast<std::size_t>(std::round(a.initial_rest_s * rate));
      if (n < 2 || n > rec.size())
        throw std::runtime_error(
            fmt::format("{}: shorter than the {:g} s initial rest", a.input, a.initial_rest_s));
      Eigen::Vector3d sigma;
      const Eigen::Vector3d b = calib::static_gyro_bias(rec.gyr, {0, n}, &sigma);
      // At rest Eq. 1 reads raw = b: the bias needs no S, so S is kept.
      r.calibration = sensor::AxisCalibration(cal.gyr.scale_misalignment(), b);
      r.bias_sigma = sigma;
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
    lines.push_back(fmt::format("gyroscope ({}): residual RMS {:.3f} before, {:.4f} after ({})",
                                method, r.rms_before, r.rms_after,
                                a.turntable.empty() ? "deg per motion" : "deg/s per step"));
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format("  b = [{:.4f}, {:.4f}, {:.4f}] +- [{:.1e}, {:.1e}, {:.1e}] deg/s",
                                r.calibration.bias()[0] / kDeg, r.calibration.bias()[1] / kDeg,
                                r.calibration.bias()[2] / kDeg, r.bias_sigma[0] / kDeg,
                                r.bias_sigma[1] / kDeg, r.bias_sigma[2] / kDeg));
    report["gyr"] = {{"method", method},
                     {"rms_before", r.rms_before},
                     {"rms_after", r.rms_after},
                     {"residuals", r.residual_after},
                     {"bias_sigma_rad_s", vec_json(r.bias_sigma)},
                     {"warnings", r.warnings}};
  } else {
    if (cal.acc.is_identity())
      warnings.push_back(
          "magnetometer: no accelerometer calibration given (--merge): aligning to the raw "
          "accelerometer axes");
    calib::MagCalOptions o;
    o.field_ut = a.field_ut;
    o.detection = det;
    o.lm = lm;
    stage = "magnetometer fit";
    const calib::MagCalResult r =
        calib::calibrate_magnetometer(rec.mag, rec.acc, rec.gyr, rate, cal.acc, o);
    done();
    cal.mag = r.calibration;
    for (const auto& w : r.warnings) warnings.push_back("magnetometer: " + w);
    lines.push_back(fmt::format(
        "magnetometer: {} samples, {} static poses; field norm {:.2f} +- {:.2f} uT (range {:.2f}) "
        "raw, {:.2f} +- {:.3f} uT (range {:.3f}) calibrated",
        r.samples, r.poses, r.before.mean, r.before.std, r.before.max - r.before.min, r.after.mean,
        r.after.std, r.after.max - r.after.min));
    lines.push_back(fmt::format(
        "  dip {:.2f} deg (scatter over poses {:.3f} deg before alignment, {:.3f} after); "
        "alignment rotation {:.3f} deg",
        r.dip_deg, r.dip_std_before_deg, r.dip_std_after_deg, r.alignment_angle_deg));
    lines.push_back(fmt::format("  S = {}", matrix_str(r.calibration.scale_misalignment())));
    lines.push_back(fmt::format("  b = [{:.3f}, {:.3f}, {:.3f}] uT", r.calibration.bias()[0],
                                r.calibration.bias()[1], r.calibration.bias()[2]));
    report["mag"] = {{"method", "ellipsoid fit, constant-dip alignment"},
                     {"samples", r.samples},
                     {"poses", r.poses},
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
  for (const auto& w : warnings) fmt::print(stderr, "mimu: warning: {}\n", w);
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
                  "The recording starts at rest this long, s (sets the static threshold)")
      ->capture_default_str();
  cmd->add_option("--threshold", a->threshold,
                  "Static if the accelerometer variance < this x the initial rest's")
      ->capture_default_str();
  a->node_opt = cmd->add_option("--node-id", a->node_id, "Node id to record");
  cmd->add_option("--sensor-model", a->sensor_model, "Sensor model to record");
  cmd->add_option("--date", a->date, "Date to record (default: now, UTC)");
  a->temp_opt = cmd->add_option("--temperature", a->temperature, "Temperature to record, deg C");
  cmd->add_flag("-q,--quiet", a->quiet, "Print only warnings");
  cmd->callback([a] { run_calibrate(*a); });
}

}  // namespace mimu::cli
