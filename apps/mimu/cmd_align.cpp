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
  double max_offset_s = 2.0, min_correlation = 0.9, max_residual = 0.2;
  bool quiet = false, robust = false, force = false;
};

void run(const AlignArgs& a) {
  const io::Recording imu = io::read_recording(a.imu);
  const sim::OpticalTrack track = exp::read_optical_csv(a.optical);
  exp::AlignOptions opt;
  opt.max_offset_s = a.max_offset_s;
  opt.robust = a.robust;
  opt.min_correlation = a.min_correlation;
  opt.max_relative_residual = a.max_residual;
  if (!a.calibration.empty()) opt.calibration = sensor::read_calibration_json(a.calibration);
  exp::AlignResult r;
  try {
    r = exp::estimate_alignment(imu, track, opt);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(fmt::format("{} / {}: {}", a.imu, a.optical, e.what()));
  }
  const std::vector<std::string> bad = exp::alignment_quality_failures(r, opt);
  // The fit quality, always (stderr when refused, so it sits beside the error).
  const std::string quality = fmt::format(
      "fit quality: rate-norm correlation {:.3f} (need {:.2f}), rate residual {:.1f} deg/s = "
      "{:.1f} "
      "% of the rms rate (limit {:.0f} %) over {} pairs{}",
      r.correlation, opt.min_correlation, r.rate_residual_dps, 100 * r.relative_residual,
      100 * opt.max_relative_residual, r.rate_samples,
      a.robust ? fmt::format("; robust: {} glitch frames dropped, {} pairs trimmed",
                             r.glitch_frames, r.trimmed_pairs)
               : "");
  if (!bad.empty() && !a.force) {
    std::string why;
    for (const auto& b : bad) why += "\n  " + b;
    throw std::runtime_error(fmt::format(
        "{} / {}: alignment refused, {} not written; {}{}\n  {}(--force writes it anyway)", a.imu,
        a.optical, a.output, quality, why,
        a.robust ? "check the optical track for swapped or mislabelled markers "
                 : "try --robust, which drops glitch frames; "));
  }
  if (!bad.empty())
    for (const auto& b : bad) fmt::print(stderr, "mimu: warning: {} (--force)\n", b);
  io::write_broad_hdf5(a.output, exp::aligned_recording(imu, r.cleaned, r));
  auto q = [](const Eigen::Vector4d& v) { return std::vector<double>{v[0], v[1], v[2], v[3]}; };
  const nlohmann::ordered_json j = {{"imu", a.imu},
                                    {"optical", a.optical},
                                    {"time_offset_s", r.time_offset_s},
                                    {"correlation", r.correlation},
                                    {"sensor_from_marker", q(r.sensor_from_marker)},
                                    {"world_from_enu", q(r.world_from_enu)},
                                    {"rate_residual_dps", r.rate_residual_dps},
                                    {"relative_residual", r.relative_residual},
                                    {"robust", a.robust},
                                    {"glitch_frames", r.glitch_frames},
                                    {"trimmed_pairs", r.trimmed_pairs},
                                    {"forced", !bad.empty()},
                                    {"quality_failures", bad},
                                    {"rate_samples", r.rate_samples},
                                    {"rest_samples", r.rest_samples},
                                    {"heading_samples", r.heading_samples}};
  if (!a.json_out.empty()) {
    std::ofstream f(a.json_out);
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error(fmt::format("{}: cannot write", a.json_out));
  }
  if (!a.quiet) fmt::print("{}\n", quality);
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
  cmd->add_flag("--robust", a->robust,
                "Drop optical glitch frames (marker swaps, flips) and trim outlier rate pairs "
                "before fitting the rotation");
  cmd->add_option("--min-correlation", a->min_correlation,
                  "Refuse below this rate-norm correlation")
      ->check(CLI::Range(-1.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--max-residual", a->max_residual,
                  "Refuse above this rate residual, as a share of the rms rate")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_flag("--force", a->force, "Write the aligned recording even when the fit is refused");
  cmd->add_flag("-q,--quiet", a->quiet, "Print nothing on success");
  cmd->callback([a] { run(*a); });
}

}  // namespace mimu::cli
