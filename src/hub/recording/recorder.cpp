#include "mimu/hub/recording/recorder.hpp"

#include <fmt/format.h>

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>

#include "mimu/io/hdf5_util.hpp"
#include "mimu/io/recording.hpp"

namespace mimu::hub {
namespace {

using io::IoError;
namespace h5 = io::h5;

constexpr hsize_t kChunkRows = 1024;

// A group name from a node name: HDF5 reserves '/' and a leading '.'; two
// nodes with the same name get distinct groups.
std::vector<std::string> group_names(const std::vector<NodeInfo>& nodes) {
  std::vector<std::string> out;
  std::set<std::string> used;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    std::string g = nodes[i].name;
    for (char& c : g)
      if (c == '/' || static_cast<unsigned char>(c) < 32) c = '_';
    if (g.empty() || g[0] == '.') g = fmt::format("node{}", i);
    if (g == "tick" || g == "time_ns" || g == "rate_hz") g = "node_" + g;
    std::string unique = g;
    for (int k = 2; used.count(unique) > 0; ++k) unique = fmt::format("{}_{}", g, k);
    used.insert(unique);
    out.push_back(unique);
  }
  return out;
}

// One growable dataset: created with an unlimited first dimension, appended
// to in blocks. `cols` 0 means 1-D.
class Column {
 public:
  Column(const std::string& path, hid_t parent, const std::string& name, hid_t file_type,
         hid_t mem_type, std::size_t elem_size, hsize_t cols)
      : path_(path), name_(name), mem_type_(mem_type), elem_size_(elem_size), cols_(cols) {
    const int rank = cols == 0 ? 1 : 2;
    const hsize_t dims[2] = {0, cols};
    const hsize_t max[2] = {H5S_UNLIMITED, cols};
    const hsize_t chunk[2] = {kChunkRows, cols == 0 ? 1 : cols};
    h5::Handle space = h5::space_handle(H5Screate_simple(rank, dims, max));
    h5::Handle dcpl = h5::plist_handle(H5Pcreate(H5P_DATASET_CREATE));
    if (space.valid() && dcpl.valid() && H5Pset_chunk(dcpl.get(), rank, chunk) >= 0)
      id_ = h5::dataset_handle(H5Dcreate2(parent, name.c_str(), file_type, space.get(), H5P_DEFAULT,
                                          dcpl.get(), H5P_DEFAULT));
    if (!id_.valid()) fail("cannot create");
  }

  std::vector<unsigned char>& buffer() { return buf_; }

  template <typename T>
  void push(const T* values, std::size_t n) {
    const auto* b = reinterpret_cast<const unsigned char*>(values);
    buf_.insert(buf_.end(), b, b + n * sizeof(T));
  }

  // Appends the buffered rows.
  void append(hsize_t rows_before, hsize_t rows) {
    if (rows == 0) return;
    const std::size_t width = cols_ == 0 ? 1 : cols_;
    if (buf_.size() != rows * width * elem_size_) fail("internal error: buffer size mismatch");
    const int rank = cols_ == 0 ? 1 : 2;
    const hsize_t new_dims[2] = {rows_before + rows, cols_};
    const hsize_t start[2] = {rows_before, 0};
    const hsize_t count[2] = {rows, cols_};
    if (H5Dset_extent(id_.get(), new_dims) < 0) fail("cannot extend");
    h5::Handle file_space = h5::space_handle(H5Dget_space(id_.get()));
    h5::Handle mem_space = h5::space_handle(H5Screate_simple(rank, count, nullptr));
    if (!file_space.valid() || !mem_space.valid() ||
        H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0 ||
        H5Dwrite(id_.get(), mem_type_, mem_space.get(), file_space.get(), H5P_DEFAULT,
                 buf_.data()) < 0)
      fail("cannot write");
    buf_.clear();
  }

  void flush() {
    if (H5Dflush(id_.get()) < 0) fail("cannot flush");
  }

 private:
  [[noreturn]] void fail(const char* what) const {
    throw IoError(fmt::format("{}: dataset '{}': {}{}", path_, name_, what, h5::error_suffix()));
  }
  std::string path_, name_;
  hid_t mem_type_;
  std::size_t elem_size_;
  hsize_t cols_;
  h5::Handle id_;
  std::vector<unsigned char> buf_;
};

void string_attribute(const std::string& path, hid_t obj, const std::string& name,
                      const std::string& value) {
  h5::Handle type = h5::type_handle(H5Tcopy(H5T_C_S1));
  h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
  bool ok = type.valid() && space.valid() && H5Tset_size(type.get(), h5::kVariable) >= 0 &&
            H5Tset_cset(type.get(), H5T_CSET_UTF8) >= 0;
  if (ok) {
    h5::Handle attr = h5::attr_handle(
        H5Acreate2(obj, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
    const char* text = value.c_str();
    ok = attr.valid() && H5Awrite(attr.get(), type.get(), &text) >= 0;
  }
  if (!ok)
    throw IoError(
        fmt::format("{}: attribute '{}': cannot write{}", path, name, h5::error_suffix()));
}

void number_attribute(const std::string& path, hid_t obj, const std::string& name, double value) {
  h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
  h5::Handle attr;
  if (space.valid())
    attr = h5::attr_handle(
        H5Acreate2(obj, name.c_str(), H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0)
    throw IoError(
        fmt::format("{}: attribute '{}': cannot write{}", path, name, h5::error_suffix()));
}

struct NodeColumns {
  h5::Handle group;
  std::vector<Column> cols;  // in the order of push_node below
};

}  // namespace

struct Recorder::Impl {
  RecorderOptions opt;
  std::string path;
  h5::Handle file;
  std::vector<Column> root;  // tick, time_ns, rate_hz
  std::vector<NodeColumns> nodes;
  hsize_t rows_on_disk = 0, rows_buffered = 0;
  std::int64_t last_flush_time_ns = 0;
  bool have_flush_time = false;
  bool closed = false;

  void create() {
    const h5::Session session;
    // SWMR needs the latest file format (HDF5 >= 1.10's chunk indexes and
    // object headers with checksums).
    h5::Handle fapl = h5::plist_handle(H5Pcreate(H5P_FILE_ACCESS));
    if (!fapl.valid() || H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0)
      throw IoError(
          fmt::format("{}: cannot set up the file access list{}", path, h5::error_suffix()));
    file = h5::file_handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()));
    if (!file.valid())
      throw IoError(fmt::format("{}: cannot create HDF5 file{}", path, h5::error_suffix()));
    const hid_t f = file.get();
    string_attribute(path, f, "format", kHubRecordingFormat);
    number_attribute(path, f, "format_version", kHubRecordingVersion);
    string_attribute(path, f, "metadata", opt.metadata.is_null() ? "{}" : opt.metadata.dump());
    const std::vector<std::string> groups = group_names(opt.nodes);
    nlohmann::json names = nlohmann::json::array();
    for (const auto& g : groups) names.push_back(g);
    string_attribute(path, f, "nodes", names.dump());
    root.emplace_back(path, f, "tick", H5T_STD_U64LE, H5T_NATIVE_UINT64, 8, 0);
    root.emplace_back(path, f, "time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, 8, 0);
    root.emplace_back(path, f, "rate_hz", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 8, 0);
    for (std::size_t i = 0; i < opt.nodes.size(); ++i) {
      NodeColumns nc;
      nc.group =
          h5::group_handle(H5Gcreate2(f, groups[i].c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
      if (!nc.group.valid())
        throw IoError(
            fmt::format("{}: group '{}': cannot create{}", path, groups[i], h5::error_suffix()));
      const hid_t g = nc.group.get();
      const NodeInfo& n = opt.nodes[i];
      string_attribute(path, g, "name", n.name);
      string_attribute(path, g, "model", n.model);
      string_attribute(path, g, "serial", n.serial);
      string_attribute(path, g, "info",
                       fmt::format("mimu hub recording, node {} '{}' ({}, serial {}); imu_* are "
                                   "calibrated, raw_* as the node sent them",
                                   i, n.name, n.model, n.serial));
      auto& c = nc.cols;
      for (const char* name : {"imu_gyr", "imu_acc", "imu_mag", "raw_gyr", "raw_acc", "raw_mag"})
        c.emplace_back(path, g, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 8, 3);
      c.emplace_back(path, g, "est_quat", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 8, 4);
      c.emplace_back(path, g, "time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, 8, 0);
      c.emplace_back(path, g, "counter", H5T_STD_U16LE, H5T_NATIVE_UINT16, 2, 0);
      c.emplace_back(path, g, "device_time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, 8, 0);
      c.emplace_back(path, g, "receive_time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, 8, 0);
      c.emplace_back(path, g, "status", H5T_STD_U8LE, H5T_NATIVE_UINT8, 1, 0);
      c.emplace_back(path, g, "filter_flags", H5T_STD_U32LE, H5T_NATIVE_UINT32, 4, 0);
      nodes.push_back(std::move(nc));
    }
    // From here on no object may be created: the file is a consistent HDF5
    // file after every flush.
    if (H5Fstart_swmr_write(f) < 0)
      throw IoError(fmt::format("{}: cannot start SWMR writing{}", path, h5::error_suffix()));
  }

  void push(const Frame& fr) {
    root[0].push(&fr.tick, 1);
    root[1].push(&fr.time_ns, 1);
    root[2].push(&fr.rate_hz, 1);
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    const double no_mag[3] = {nan, nan, nan};
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      const NodeFrame& n = fr.nodes[i];
      auto& c = nodes[i].cols;
      const bool mag = n.raw.has_mag && n.raw.status == NodeStatus::kOk;
      c[0].push(n.gyr.data(), 3);
      c[1].push(n.acc.data(), 3);
      c[2].push(mag ? n.mag.data() : no_mag, 3);
      c[3].push(n.raw.gyr.data(), 3);
      c[4].push(n.raw.acc.data(), 3);
      c[5].push(mag ? n.raw.mag.data() : no_mag, 3);
      c[6].push(n.quat.data(), 4);
      c[7].push(&fr.time_ns, 1);
      c[8].push(&n.raw.counter, 1);
      c[9].push(&n.raw.device_time_ns, 1);
      c[10].push(&n.raw.receive_time_ns, 1);
      const auto status = static_cast<std::uint8_t>(n.raw.status);
      c[11].push(&status, 1);
      c[12].push(&n.filter_flags, 1);
    }
    ++rows_buffered;
  }

  void flush() {
    const h5::Session session;
    for (auto& c : root) c.append(rows_on_disk, rows_buffered);
    for (auto& n : nodes)
      for (auto& c : n.cols) c.append(rows_on_disk, rows_buffered);
    rows_on_disk += rows_buffered;
    rows_buffered = 0;
    // Every dataset first, then the file: in SWMR mode each flush leaves a
    // file a reader (or a reader after a crash) sees whole.
    if (H5Fflush(file.get(), H5F_SCOPE_GLOBAL) < 0)
      throw IoError(fmt::format("{}: cannot flush{}", path, h5::error_suffix()));
    // Then to the disk itself: a crash or a power loss costs at most the
    // frames since the last flush (flush_interval_s).
    void* handle = nullptr;
    if (H5Fget_vfd_handle(file.get(), H5P_DEFAULT, &handle) >= 0 && handle != nullptr &&
        ::fsync(*static_cast<int*>(handle)) != 0)
      throw IoError(fmt::format("{}: fsync failed: {}", path, std::strerror(errno)));
  }
};

Recorder::Recorder(RecorderOptions options) : impl_(std::make_unique<Impl>()) {
  if (!(options.flush_interval_s > 0.0) || !std::isfinite(options.flush_interval_s))
    throw std::invalid_argument(
        fmt::format("recorder: flush_interval_s must be > 0, found {}", options.flush_interval_s));
  if (options.nodes.empty())
    throw std::invalid_argument(fmt::format("{}: recorder: no nodes", options.path.string()));
  impl_->path = options.path.string();
  impl_->opt = std::move(options);
  impl_->create();
}

Recorder::~Recorder() {
  try {
    close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mimu hub: recorder: %s\n", e.what());
  }
}

const std::filesystem::path& Recorder::path() const {
  return impl_->opt.path;
}

void Recorder::write(const Frame& frame) {
  const std::lock_guard lock(mutex_);
  Impl& m = *impl_;
  if (m.closed) throw std::logic_error(fmt::format("{}: recorder is closed", m.path));
  if (frame.nodes.size() != m.nodes.size())
    throw std::invalid_argument(fmt::format("{}: frame {} has {} nodes, the recording {}", m.path,
                                            frame.tick, frame.nodes.size(), m.nodes.size()));
  if (!m.have_flush_time) {
    m.last_flush_time_ns = frame.time_ns;
    m.have_flush_time = true;
  }
  m.push(frame);
  ++written_;
  const auto interval_ns = static_cast<std::int64_t>(m.opt.flush_interval_s * 1e9);
  if (frame.time_ns - m.last_flush_time_ns >= interval_ns) {
    m.flush();
    m.last_flush_time_ns = frame.time_ns;
    flushed_ = written_.load();
  }
}

void Recorder::flush() {
  const std::lock_guard lock(mutex_);
  if (impl_->closed) return;
  impl_->flush();
  flushed_ = written_.load();
}

void Recorder::close() {
  const std::lock_guard lock(mutex_);
  Impl& m = *impl_;
  if (m.closed) return;
  m.closed = true;
  m.flush();
  flushed_ = written_.load();
  const h5::Session session;
  m.root.clear();
  m.nodes.clear();
  if (!m.file.close()) throw IoError(fmt::format("{}: cannot close{}", m.path, h5::error_suffix()));
}

}  // namespace mimu::hub
