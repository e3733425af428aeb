#include "mimu/body/session_files.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "mimu/io/hdf5_util.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::body {
namespace fs = std::filesystem;
namespace h5 = io::h5;
namespace {

bool exists_link(hid_t loc, const std::string& name) {
  return H5Lexists(loc, name.c_str(), H5P_DEFAULT) > 0;
}

bool is_group(hid_t loc, const std::string& name) {
  if (!exists_link(loc, name)) return false;
  const hid_t o = H5Oopen(loc, name.c_str(), H5P_DEFAULT);
  if (o < 0) return false;
  const bool group = H5Iget_type(o) == H5I_GROUP;
  H5Oclose(o);
  return group;
}

herr_t collect_link(hid_t, const char* name, const H5L_info_t*, void* data) {
  static_cast<std::vector<std::string>*>(data)->emplace_back(name);
  return 0;
}

std::vector<std::string> links(hid_t loc) {
  std::vector<std::string> out;
  hsize_t idx = 0;
  H5Literate(loc, H5_INDEX_NAME, H5_ITER_NATIVE, &idx, &collect_link, &out);
  return out;
}

h5::Handle open_readonly(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw io::IoError(fmt::format("{}: no such file", path));
  h5::Handle f = h5::file_handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!f.valid())
    f = h5::file_handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, H5P_DEFAULT));
  if (!f.valid())
    throw io::IoError(fmt::format("{}: cannot open as HDF5{}", path, h5::error_suffix()));
  return f;
}

// A float dataset of N x cols (cols 0: one-dimensional), as doubles.
std::vector<double> read_doubles(const std::string& file, hid_t loc, const std::string& name,
                                 std::size_t cols, std::size_t* rows) {
  h5::Handle d = h5::dataset_handle(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.valid())
    throw io::IoError(
        fmt::format("{}: dataset '{}': cannot open{}", file, name, h5::error_suffix()));
  h5::Handle space = h5::space_handle(H5Dget_space(d.get()));
  const std::vector<hsize_t> dims = h5::extent(space.get());
  const bool ok = cols == 0 ? dims.size() == 1 : dims.size() == 2 && dims[1] == cols;
  if (!ok)
    throw io::IoError(fmt::format("{}: dataset '{}': expected {}, found {}", file, name,
                                  cols == 0 ? "N values" : fmt::format("N x {}", cols),
                                  h5::describe_extent(dims)));
  *rows = dims.empty() ? 0 : static_cast<std::size_t>(dims[0]);
  std::vector<double> v(*rows * std::max<std::size_t>(cols, 1));
  if (!v.empty() &&
      H5Dread(d.get(), H5T_NATIVE_DOUBLE, h5::kAll, h5::kAll, H5P_DEFAULT, v.data()) < 0)
    throw io::IoError(
        fmt::format("{}: dataset '{}': cannot read{}", file, name, h5::error_suffix()));
  return v;
}

std::vector<Eigen::Vector3d> read_rows3(const std::string& file, hid_t loc, const std::string& name,
                                        std::size_t* rows) {
  const std::vector<double> v = read_doubles(file, loc, name, 3, rows);
  std::vector<Eigen::Vector3d> out(*rows);
  for (std::size_t k = 0; k < *rows; ++k)
    out[k] = Eigen::Vector3d(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
  return out;
}

std::optional<double> read_rate_attribute(const std::string& file, hid_t loc,
                                          const std::string& where) {
  if (H5Aexists(loc, "sampling_rate") <= 0) return std::nullopt;
  h5::Handle a = h5::attr_handle(H5Aopen(loc, "sampling_rate", H5P_DEFAULT));
  double r = 0;
  if (!a.valid() || H5Aread(a.get(), H5T_NATIVE_DOUBLE, &r) < 0 || !std::isfinite(r) || r <= 0)
    throw io::IoError(fmt::format("{}: attribute '{}sampling_rate': expected a positive rate in Hz",
                                  file, where));
  return r;
}

// Time of a group (its own time_s/time_ns/sampling_rate, else the file's).
struct Clock {
  std::vector<std::int64_t> time_ns;
  std::optional<double> rate;
};

Clock read_clock(const std::string& file, hid_t loc, const std::string& where) {
  Clock c;
  c.rate = read_rate_attribute(file, loc, where);
  std::size_t n = 0;
  if (exists_link(loc, "time_s")) {
    const auto s = read_doubles(file, loc, "time_s", 0, &n);
    for (std::size_t k = 0; k < n; ++k) {
      if (!std::isfinite(s[k]))
        throw io::IoError(
            fmt::format("{}: dataset '{}time_s': value at row {} is not finite", file, where, k));
      c.time_ns.push_back(std::llround(s[k] * 1e9));
    }
  } else if (exists_link(loc, "time_ns")) {
    h5::Handle d = h5::dataset_handle(H5Dopen2(loc, "time_ns", H5P_DEFAULT));
    h5::Handle space = h5::space_handle(d.valid() ? H5Dget_space(d.get()) : -1);
    const auto dims = h5::extent(space.get());
    if (dims.size() != 1)
      throw io::IoError(fmt::format("{}: dataset '{}time_ns': expected N values", file, where));
    c.time_ns.resize(static_cast<std::size_t>(dims[0]));
    if (!c.time_ns.empty() &&
        H5Dread(d.get(), H5T_NATIVE_INT64, h5::kAll, h5::kAll, H5P_DEFAULT, c.time_ns.data()) < 0)
      throw io::IoError(fmt::format("{}: dataset '{}time_ns': cannot read", file, where));
  }
  for (std::size_t k = 1; k < c.time_ns.size(); ++k)
    if (c.time_ns[k] <= c.time_ns[k - 1])
      throw io::IoError(
          fmt::format("{}: dataset '{}time': time does not increase at row {}", file, where, k));
  return c;
}

io::Recording read_group(const std::string& file, hid_t root, const std::string& group,
                         const Clock& file_clock) {
  h5::Handle g = h5::group_handle(H5Gopen2(root, group.c_str(), H5P_DEFAULT));
  if (!g.valid()) throw io::IoError(fmt::format("{}: cannot open group '{}'", file, group));
  const std::string where = group + "/";
  io::Recording rec;
  rec.source = file + "#" + group;
  std::size_t n = 0, m = 0;
  rec.gyr = read_rows3(file, g.get(), "imu_gyr", &n);
  rec.acc = read_rows3(file, g.get(), "imu_acc", &m);
  if (m != n)
    throw io::IoError(
        fmt::format("{}: dataset '{}imu_acc': {} rows, but imu_gyr has {}", file, where, m, n));
  for (std::size_t k = 0; k < n; ++k)
    if (!rec.gyr[k].allFinite() || !rec.acc[k].allFinite())
      throw io::IoError(
          fmt::format("{}: group '{}': non-finite gyro or accelerometer row {}", file, group, k));
  if (exists_link(g.get(), "imu_mag")) {
    rec.mag = read_rows3(file, g.get(), "imu_mag", &m);
    if (m != n)
      throw io::IoError(
          fmt::format("{}: dataset '{}imu_mag': {} rows, but imu_gyr has {}", file, where, m, n));
  } else {
    rec.mag.assign(n, Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  }
  Clock c = read_clock(file, g.get(), where);
  if (c.time_ns.empty()) c.time_ns = file_clock.time_ns;
  if (!c.rate) c.rate = file_clock.rate;
  if (!c.time_ns.empty() && c.time_ns.size() != n)
    throw io::IoError(fmt::format("{}: group '{}': {} time stamps for {} samples", file, group,
                                  c.time_ns.size(), n));
  if (!c.rate) {
    if (c.time_ns.size() < 2)
      throw io::IoError(fmt::format(
          "{}: group '{}': no sampling_rate attribute and no time_s/time_ns to derive it", file,
          group));
    std::vector<std::int64_t> d;
    for (std::size_t k = 1; k < c.time_ns.size(); ++k) d.push_back(c.time_ns[k] - c.time_ns[k - 1]);
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    c.rate = 1e9 / static_cast<double>(d[d.size() / 2]);
  }
  rec.sampling_rate_hz = *c.rate;
  if (c.time_ns.empty())
    for (std::size_t k = 0; k < n; ++k)
      c.time_ns.push_back(std::llround(1e9 * static_cast<double>(k) / rec.sampling_rate_hz));
  rec.time_ns = std::move(c.time_ns);
  return rec;
}

std::string trim(std::string s) {
  const auto a = s.find_first_not_of(" \t");
  const auto b = s.find_last_not_of(" \t");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

bool has_mag(const io::Recording& r) {
  return std::any_of(r.mag.begin(), r.mag.end(), [](const auto& m) { return m.allFinite(); });
}

}  // namespace

std::string NodeMap::lookup(const std::string& model_node) const {
  const auto it = nodes.find(model_node);
  return it == nodes.end() ? model_node : it->second;
}

NodeMap read_node_map(const std::string& spec, const BodyModel* model) {
  NodeMap m;
  std::error_code ec;
  if (fs::is_regular_file(spec, ec)) {
    m.source = spec;
    std::ifstream in(spec);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::parse_error& e) {
      throw BodyError(fmt::format("{}: not valid JSON ({})", spec, e.what()));
    }
    const nlohmann::json* obj = &j;
    if (j.is_object() && j.contains("nodes")) {
      obj = &j.at("nodes");
      for (const auto& [k, v] : j.items()) {
        if (k == "nodes" || k == "description") continue;
        if (k == "drop_node_axes") {
          if (!v.is_boolean())
            throw BodyError(
                fmt::format("{}: field 'drop_node_axes': expected true or false", spec));
          m.drop_node_axes = v.get<bool>();
        } else if (k == "node_axes") {
          if (!v.is_object())
            throw BodyError(fmt::format("{}: field 'node_axes': expected an object", spec));
          m.node_axes = v;
        } else {
          throw BodyError(fmt::format(
              "{}: field '{}': unknown (known: nodes, node_axes, drop_node_axes, description)",
              spec, k));
        }
      }
    }
    if (!obj->is_object())
      throw BodyError(fmt::format(
          "{}: expected an object {{\"<model node>\": \"<recording node>\", ...}} (or one "
          "under \"nodes\")",
          spec));
    for (const auto& [k, v] : obj->items()) {
      if (!v.is_string() || v.get<std::string>().empty())
        throw BodyError(
            fmt::format("{}: field 'nodes.{}': expected the recording's node name", spec, k));
      m.nodes[k] = v.get<std::string>();
    }
  } else {
    m.source = "--map";
    std::size_t start = 0;
    while (start <= spec.size()) {
      const std::size_t comma = std::min(spec.find(',', start), spec.size());
      const std::string item = trim(spec.substr(start, comma - start));
      start = comma + 1;
      if (item.empty()) continue;
      const auto eq = item.find('=');
      if (eq == std::string::npos || trim(item.substr(0, eq)).empty() ||
          trim(item.substr(eq + 1)).empty())
        throw BodyError(fmt::format(
            "--map '{}': '{}' is neither a JSON file nor MODEL_NODE=RECORDING_NODE", spec, item));
      m.nodes[trim(item.substr(0, eq))] = trim(item.substr(eq + 1));
    }
  }
  std::vector<std::string> keys;
  for (const auto& [k, v] : m.nodes) keys.push_back(k);
  for (const auto& [k, v] : m.node_axes.items()) keys.push_back(k);
  if (model != nullptr)
    for (const std::string& k : keys) {
      const bool known = std::any_of(model->segments.begin(), model->segments.end(),
                                     [&](const Segment& s) { return s.node == k; });
      if (!known) {
        std::vector<std::string> names;
        for (const Segment& s : model->segments) names.push_back(s.node);
        throw BodyError(fmt::format("{}: '{}' is not a node of the model '{}' ({}); its nodes: {}",
                                    m.source, k, model->name, model->source,
                                    fmt::join(names, ", ")));
      }
    }
  return m;
}

BodyModel apply_map(const BodyModel& model, const NodeMap& map) {
  if (!map.drop_node_axes && map.node_axes.empty()) return model;
  // Re-parse through the model reader so the node_axes get its checks.
  nlohmann::json j;
  j["name"] = model.name;
  j["segments"] = nlohmann::json::array();
  for (const Segment& s : model.segments) {
    nlohmann::json e;
    e["name"] = s.name;
    e["node"] = s.node;
    if (s.parent >= 0) {
      e["parent"] = model.segments[static_cast<std::size_t>(s.parent)].name;
      e["joint"] = s.joint;
      e["joint_type"] = joint_type_name(s.joint_type);
    }
    e["side"] = side_name(s.side);
    e["offset_m"] = {s.offset_m.x(), s.offset_m.y(), s.offset_m.z()};
    if (s.end_m) e["end_m"] = {s.end_m->x(), s.end_m->y(), s.end_m->z()};
    if (s.has_node_axes && !map.drop_node_axes)
      e["node_axes"] = {
          {"anterior", {s.node_anterior.x(), s.node_anterior.y(), s.node_anterior.z()}},
          {"superior", {s.node_superior.x(), s.node_superior.y(), s.node_superior.z()}}};
    if (map.node_axes.contains(s.node)) {
      if (map.node_axes.at(s.node).is_null()) {
        e.erase("node_axes");
      } else {
        e["node_axes"] = map.node_axes.at(s.node);
      }
    }
    j["segments"].push_back(e);
  }
  BodyModel m =
      parse_body_model(j, fmt::format("{} with the node_axes of {}", model.source, map.source));
  m.source = model.source;
  return m;
}

const char* layout_name(SessionLayout l) {
  switch (l) {
    case SessionLayout::kMultiNodeFile:
      return "multi-node HDF5 file";
    case SessionLayout::kHubRecording:
      return "hub recording";
    case SessionLayout::kNodeFiles:
      break;
  }
  return "one file per node";
}

std::vector<std::string> SessionInput::store_targets() const {
  std::vector<std::string> out;
  for (const auto& f : files)
    if (std::find(out.begin(), out.end(), f) == out.end()) out.push_back(f);
  return out;
}

std::vector<std::string> multi_node_groups(const std::string& path) {
  const h5::Session session;
  h5::Handle f = open_readonly(path);
  std::vector<std::string> out;
  if (exists_link(f.get(), "imu_gyr")) return out;
  for (const std::string& name : links(f.get())) {
    if (!is_group(f.get(), name)) continue;
    h5::Handle g = h5::group_handle(H5Gopen2(f.get(), name.c_str(), H5P_DEFAULT));
    if (g.valid() && exists_link(g.get(), "imu_gyr")) out.push_back(name);
  }
  return out;
}

std::vector<std::string> node_files(const std::string& in, const BodyModel& model,
                                    const NodeMap& map) {
  std::error_code ec;
  const fs::path p(in);
  const bool dir = fs::is_directory(p, ec);
  std::vector<std::string> out, missing;
  for (const Segment& s : model.segments) {
    const std::string node = map.lookup(s.node);
    const fs::path f =
        dir ? p / (node + ".hdf5")
            : p.parent_path() / (p.stem().string() + "_" + node +
                                 (p.has_extension() ? p.extension().string() : ".hdf5"));
    if (!fs::is_regular_file(f, ec))
      missing.push_back(fmt::format("{} (segment '{}')", f.string(), s.name));
    out.push_back(f.string());
  }
  if (!missing.empty())
    throw BodyError(fmt::format("{}: the session lacks the node file(s) {} (model {})", in,
                                fmt::join(missing, ", "), model.source));
  return out;
}

SessionInput read_session(const std::string& in, const BodyModel& model, const NodeMap& map) {
  SessionInput s;
  s.input = in;
  std::error_code ec;
  const bool file = fs::is_regular_file(in, ec);
  if (file && io::is_hub_recording(in)) {
    s.layout = SessionLayout::kHubRecording;
    s.available = io::hub_recording_nodes(in);
  } else if (file && !(s.available = multi_node_groups(in)).empty()) {
    s.layout = SessionLayout::kMultiNodeFile;
  } else {
    s.layout = SessionLayout::kNodeFiles;
  }
  if (s.layout == SessionLayout::kNodeFiles) {
    if (file)
      throw BodyError(fmt::format(
          "{}: holds a single node (imu_gyr at the root); a body session needs a multi-node "
          "file, a hub recording, or the session's base path / folder of per-node files",
          in));
    s.files = node_files(in, model, map);
    for (std::size_t i = 0; i < model.segments.size(); ++i) {
      s.file_nodes.push_back(map.lookup(model.segments[i].node));
      s.recordings.push_back(io::read_recording(s.files[i]));
    }
  } else {
    std::vector<std::string> missing;
    for (const Segment& seg : model.segments) {
      const std::string node = map.lookup(seg.node);
      if (std::find(s.available.begin(), s.available.end(), node) == s.available.end())
        missing.push_back(fmt::format("'{}' (segment '{}')", node, seg.name));
      s.file_nodes.push_back(node);
      s.files.push_back(in);
    }
    if (!missing.empty())
      throw BodyError(fmt::format(
          "{}: no node {} for the model '{}' ({}); the {} has the nodes {}{}", in,
          fmt::join(missing, ", "), model.name, model.source, layout_name(s.layout),
          fmt::join(s.available, ", "),
          map.nodes.empty() ? "; name them with --map MODEL_NODE=FILE_NODE,... or a map JSON"
                            : fmt::format(" (map {})", map.source)));
    if (s.layout == SessionLayout::kHubRecording) {
      for (const auto& node : s.file_nodes)
        s.recordings.push_back(io::read_recording(in + "#" + node));
    } else {
      const h5::Session session;
      h5::Handle f = open_readonly(in);
      const Clock file_clock = read_clock(in, f.get(), "");
      for (const auto& node : s.file_nodes)
        s.recordings.push_back(read_group(in, f.get(), node, file_clock));
    }
  }
  s.has_magnetometer = std::all_of(s.recordings.begin(), s.recordings.end(), has_mag);
  return s;
}

std::vector<NodeSeries> fuse_session(const SessionInput& s, const BodyModel& model,
                                     const eval::RunOptions& opt, bool foot_stance_update) {
  std::vector<NodeSeries> out;
  for (std::size_t i = 0; i < s.recordings.size(); ++i) {
    eval::RunOptions o = foot_stance_update ? segment_run_options(model, i, opt) : opt;
    if (s.layout == SessionLayout::kNodeFiles) {
      const fs::path p(s.files[i]);
      const fs::path cal = p.parent_path() / (p.stem().string() + ".calibration.json");
      std::error_code ec;
      if (!o.calibration && fs::is_regular_file(cal, ec))
        o.calibration = sensor::read_calibration_json(cal.string());
    }
    const io::Recording& rec = s.recordings[i];
    NodeSeries n = fuse_node(rec, model.segments[i].node, o);
    // fuse_node counts from the first sample; give back the file's own clock.
    if (s.layout != SessionLayout::kHubRecording && !rec.time_ns.empty()) {
      const double t0 = 1e-9 * static_cast<double>(rec.time_ns.front());
      for (double& t : n.time_s) t += t0;
    }
    out.push_back(std::move(n));
  }
  return out;
}

}  // namespace mimu::body
