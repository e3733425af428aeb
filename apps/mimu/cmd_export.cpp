// mimu export: fuse recordings and write the orientations for other tools:
// OpenSim OpenSense (.sto, one column per IMU), or mimu's estimates CSV/HDF5.
#include <fmt/format.h>

#include <filesystem>

#include "commands.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/io/file_format.hpp"
#include "mimu/io/opensense.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/io/writers.hpp"
#include "mimu/sensor/calibration_image.hpp"

namespace mimu::cli {

namespace {

struct ExportArgs {
  FilterOptions filter;
  std::vector<std::string> inputs;
  std::string to, output, names, calibrations;
};

std::vector<std::string> split_names(const std::string& s) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= s.size()) {
    const std::size_t at = s.find(',', start);
    out.push_back(s.substr(start, at == std::string::npos ? std::string::npos : at - start));
    if (at == std::string::npos) break;
    start = at + 1;
  }
  return out;
}

/// One IMU per input: OpenSense wants model body names (pelvis, femur_r...),
/// which only the user knows; without --names the file names stand in.
std::vector<std::string> column_names(const ExportArgs& a) {
  if (a.names.empty()) {
    std::vector<std::string> out;
    for (const auto& f : a.inputs) out.push_back(eval::trial_name(f));
    return out;
  }
  auto out = split_names(a.names);
  if (out.size() != a.inputs.size())
    throw std::runtime_error(
        fmt::format("--names: {} names for {} inputs", out.size(), a.inputs.size()));
  for (const auto& n : out)
    if (n.empty()) throw std::runtime_error("--names: an empty name in '" + a.names + "'");
  return out;
}

/// All columns of an OpenSense table share one time base, so every input
/// must have the first one's timestamps (as a simulated chain or a hub
/// recording of one chain does).
io::OrientationTable orientation_table(const std::vector<io::Recording>& recs,
                                       const std::vector<io::Estimates>& est,
                                       const std::vector<std::string>& names) {
  io::OrientationTable t;
  t.rate_hz = recs.front().sampling_rate_hz;
  for (std::int64_t ns : est.front().time_ns) t.time_s.push_back(static_cast<double>(ns) * 1e-9);
  for (std::size_t i = 0; i < est.size(); ++i) {
    if (est[i].time_ns != est.front().time_ns)
      throw std::runtime_error(fmt::format(
          "{}: timestamps differ from those of {}; an OpenSense table needs one time base",
          recs[i].source, recs.front().source));
    t.names.push_back(names[i]);
    t.quats.emplace_back(est[i].quat.begin(), est[i].quat.end());
  }
  return t;
}

/// OUT for one input; OUT's stem + _<name> per input for several.
std::string per_input_path(const std::string& out, const std::string& name, std::size_t count) {
  if (count == 1) return out;
  const std::filesystem::path p(out);
  return (p.parent_path() / (p.stem().string() + "_" + name + p.extension().string())).string();
}

void run_export(const ExportArgs& a) {
  const auto names = column_names(a);
  const std::string want_ext = a.to == "sto" ? ".sto" : a.to == "csv" ? ".csv" : ".hdf5";
  const std::string ext = io::lower_extension(a.output);
  if (ext != want_ext && !(a.to == "hdf5" && ext == ".h5"))
    throw std::runtime_error(
        fmt::format("-o {}: --to {} writes a {} file", a.output, a.to, want_ext));
  eval::RunOptions opt = a.filter.to_run_options();
  // A calibration belongs to one node: with several inputs, one each.
  std::vector<std::string> cal_files;
  if (!a.calibrations.empty()) {
    if (!a.filter.calibration_file.empty())
      throw std::runtime_error("give --calibration or --calibrations, not both");
    cal_files = split_names(a.calibrations);
    if (cal_files.size() != a.inputs.size())
      throw std::runtime_error(fmt::format("--calibrations: {} files for {} inputs (one per input)",
                                           cal_files.size(), a.inputs.size()));
  } else if (opt.calibration && a.inputs.size() > 1) {
    throw std::runtime_error(fmt::format(
        "--calibration {} is one node's calibration and there are {} inputs; give one per input "
        "with --calibrations A.json,B.json,...",
        a.filter.calibration_file, a.inputs.size()));
  }
  const auto recs = read_recordings(a.inputs, false);
  std::vector<io::Estimates> est;
  for (std::size_t i = 0; i < recs.size(); ++i) {
    const auto& r = recs[i];
    if (!cal_files.empty()) opt.calibration = sensor::read_calibration_file(cal_files[i]);
    est.push_back(eval::run_filter(r, opt));
    eval::express_estimates(est.back(), math::EarthFrame::kEnu);
  }
  if (a.to == "sto") {
    io::write_opensense_sto(a.output, orientation_table(recs, est, names));
    fmt::print(stderr, "{} IMU(s) x {} samples fused with {}, written to {}\n", est.size(),
               est.front().size(), opt.filter, a.output);
    return;
  }
  for (std::size_t i = 0; i < est.size(); ++i) {
    const std::string path = per_input_path(a.output, names[i], est.size());
    io::write_estimates(path, est[i]);
    fmt::print(stderr, "{}: {} samples fused with {}, written to {}\n", recs[i].source,
               est[i].size(), opt.filter, path);
  }
}

}  // namespace

void add_export_command(CLI::App& app) {
  auto args = std::make_shared<ExportArgs>();
  CLI::App* cmd = app.add_subcommand(
      "export",
      "Fuse recordings, write orientations as OpenSense .sto, CSV or HDF5. Orientations are in "
      "ENU (z up); OpenSense's IMU placer takes them with sensor_to_opensim_rotations "
      "-1.5707963 0 0 (a -90 deg turn about x puts ENU's up on OpenSim's y)");
  cmd->add_option("inputs", args->inputs,
                  "Recordings (.hdf5 BROAD layout or .csv), one per IMU (e.g. the files of a "
                  "simulated chain)")
      ->required();
  cmd->add_option("--to", args->to, "Output format")
      ->check(CLI::IsMember({"sto", "csv", "hdf5"}))
      ->required();
  cmd->add_option("-o,--output", args->output,
                  "Output file; for csv/hdf5 with several inputs, <stem>_<name>.<ext> each")
      ->required();
  cmd->add_option("--names", args->names,
                  "Comma-separated IMU names, one per input (OpenSense: model bodies, e.g. "
                  "pelvis,femur_r; the _imu suffix is added); default: the file names");
  cmd->add_option("--calibrations", args->calibrations,
                  "Comma-separated node calibrations (JSON or EEPROM image), one per input, in "
                  "the inputs' order (--calibration takes one, for a single input)");
  args->filter.add_to(*cmd);
  cmd->callback([args] { run_export(*args); });
}

}  // namespace mimu::cli
