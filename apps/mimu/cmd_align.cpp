// mimu align: time offset and hand-eye rotations between an IMU recording and
// an optical reference, then the reference resampled onto the IMU's time
// base as opt_quat (include/mimu/exp/align.hpp, docs/experiments.md).
#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "mimu/exp/align.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::cli {
namespace {

struct AlignArgs {
  std::string imu, optical, output, calibration, json_out;
  double max_offset_s = 2.0;
  bool quiet = false;
};

void run(const AlignArgs& a) {
  const io::Recording imu = io::read_recording(a.imu);
  const sim::OpticalTrack track = exp::read_optical_csv(a.optical);
  exp::AlignOptions opt;
  opt.max_offset_s = a.max_offset_s;
  if (!a.calibration.empty()) opt.calibration = sensor::read_calibration_json(a.calibration);
  exp::AlignResult r;
  try {
    r = exp::estimate_alignment(imu, track, opt);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("{} / {}: {}", a.imu, a.optical, e.what()));
  }
  io::write_broad_hdf5(a.output, exp::aligned_recording(imu, track, r));
  auto q = [](const Eigen::Vector4d& v) { return std::vector<double>{v[0], v[1], v[2], v[3]}; };
  const nlohmann::ordered_json j = {{"imu", a.imu},
                                    {"optical", a.optical},
                                    {"time_offset_s", r.time_offset_s},
                                    {"correlation", r.correlation},
                                    {"sensor_from_marker", q(r.sensor_from_marker)},
                                    {"world_from_enu", q(r.world_from_enu)},
                                    {"rate_residual_dps", r.rate_residual_dps},
                                    {"rate_samples", r.rate_samples},
                                    {"rest_samples", r.rest_samples},
                                    {"heading_samples", r.heading_samples}};
  if (!a.json_out.empty()) {
    std::ofstream f(a.json_out);
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error(fmt::format("{}: cannot write", a.json_out));
  }
  if (!a.quiet)
    fmt::print(
        "{}: offset {:.6f} s (optical - IMU, correlation {:.3f}), sensor<-marker [{:.6f}], "
        "optical world<-ENU [{:.6f}]\n",
        a.output, r.time_offset_s, r.correlation, fmt::join(q(r.sensor_from_marker), ", "),
        fmt::join(q(r.world_from_enu), ", "));
}

}  // namespace

void add_align_command(CLI::App& app) {
  auto a = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align",
      "Align an optical reference to an IMU recording (clock offset, hand-eye rotations) and "
      "write the recording with opt_quat for mimu eval");
  cmd->add_option("imu", a->imu, "IMU recording (.hdf5 BROAD layout or .csv)")->required();
  cmd->add_option("optical", a->optical, "Optical track CSV: time_ns,qw,qx,qy,qz")->required();
  cmd->add_option("-o,--output", a->output, "Aligned recording (.hdf5)")->required();
  cmd->add_option("--calibration", a->calibration, "Node calibration JSON for the raw readings");
  cmd->add_option("--max-offset", a->max_offset_s, "Clock offsets searched in +-this (s)")
      ->check(CLI::Range(0.01, 600.0))
      ->capture_default_str();
  cmd->add_option("--json", a->json_out, "Also write the alignment found as JSON");
  cmd->add_flag("-q,--quiet", a->quiet, "Print nothing on success");
  cmd->callback([a] { run(*a); });
}

}  // namespace mimu::cli
