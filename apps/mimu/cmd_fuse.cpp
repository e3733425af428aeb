// mimu fuse: orientation per sample, as quaternion and ZXY Euler angles.
#include <fmt/format.h>

#include "commands.hpp"
#include "mimu/fusion/sample.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/io/writers.hpp"

namespace mimu::cli {

namespace {
struct FuseArgs {
  FilterOptions filter;
  std::string input, output, frame = "enu";
};

void run_fuse(const FuseArgs& a) {
  const auto frame = math::parse_earth_frame(a.frame);
  if (!frame) throw std::runtime_error("--frame: expected enu, ned or nwu, got " + a.frame);
  const eval::RunOptions opt = a.filter.to_run_options();
  const io::Recording rec = io::read_recording(a.input);
  io::Estimates est = eval::run_filter(rec, opt);
  eval::express_estimates(est, *frame);
  io::write_estimates(a.output, est);
  std::size_t rejected = 0;
  for (auto f : est.flags)
    if (f & (fusion::kFlagBadTime | fusion::kFlagBadGyr)) ++rejected;
  fmt::print(stderr, "{}: {} samples fused with {} ({} rejected), written to {}\n", a.input,
             est.size(), opt.filter, rejected, a.output);
}
}  // namespace

void add_fuse_command(CLI::App& app) {
  auto args = std::make_shared<FuseArgs>();
  CLI::App* cmd = app.add_subcommand("fuse", "Run a filter over a recording, write orientations");
  cmd->add_option("input", args->input, "Recording (.hdf5 BROAD layout or .csv)")->required();
  cmd->add_option("-o,--output", args->output, "Output file (.csv or .hdf5)")->required();
  cmd->add_option("--frame", args->frame, "Earth frame of the output: enu, ned, nwu")
      ->check(CLI::IsMember({"enu", "ned", "nwu"}))
      ->capture_default_str();
  args->filter.add_to(*cmd);
  cmd->callback([args] { run_fuse(*args); });
}

}  // namespace mimu::cli
