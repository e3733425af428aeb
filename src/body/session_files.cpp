#include "mimu/body/session_files.hpp"

#include <fmt/format.h>

#include <filesystem>

#include "mimu/io/readers.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::body {
namespace fs = std::filesystem;

std::vector<std::string> node_files(const std::string& in, const BodyModel& model) {
  std::error_code ec;
  const fs::path p(in);
  const bool dir = fs::is_directory(p, ec);
  std::vector<std::string> out, missing;
  for (const Segment& s : model.segments) {
    const fs::path f =
        dir ? p / (s.node + ".hdf5")
            : p.parent_path() / (p.stem().string() + "_" + s.node +
                                 (p.has_extension() ? p.extension().string() : ".hdf5"));
    if (!fs::is_regular_file(f, ec)) missing.push_back(f.string());
    out.push_back(f.string());
  }
  if (!missing.empty())
    throw BodyError(fmt::format("{}: the session lacks the node file(s) {} (model {})", in,
                                fmt::join(missing, ", "), model.source));
  return out;
}

std::vector<NodeSeries> fuse_session(const std::vector<std::string>& files, const BodyModel& model,
                                     const eval::RunOptions& opt) {
  std::vector<NodeSeries> out;
  for (std::size_t i = 0; i < files.size(); ++i) {
    const io::Recording rec = io::read_recording(files[i]);
    eval::RunOptions o = opt;
    const fs::path p(files[i]);
    const fs::path cal = p.parent_path() / (p.stem().string() + ".calibration.json");
    std::error_code ec;
    if (!o.calibration && fs::is_regular_file(cal, ec))
      o.calibration = sensor::read_calibration_json(cal.string());
    out.push_back(fuse_node(rec, model.segments[i].node, o));
  }
  return out;
}

}  // namespace mimu::body
