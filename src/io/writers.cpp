#include "mimu/io/writers.hpp"

#include "mimu/io/file_format.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <system_error>

#include "mimu/io/hdf5_util.hpp"

namespace mimu::io {
namespace {

// quat and time_ns are what every consumer needs; euler_zxy and flags are
// optional but, when present, must line up with them sample by sample.
void check_estimates(const std::string& path, const Estimates& est) {
  if (est.quat.empty() || est.time_ns.empty()) {
    throw IoError(fmt::format("{}: nothing to write: quat has {} rows and time_ns {}", path,
                              est.quat.size(), est.time_ns.size()));
  }
  const std::size_t n = est.quat.size();
  auto check = [&](std::size_t m, const char* name) {
    if (m != n) {
      throw IoError(fmt::format("{}: field '{}' has {} rows, but 'quat' has {}", path, name, m, n));
    }
  };
  check(est.time_ns.size(), "time_ns");
  if (!est.euler_zxy.empty()) check(est.euler_zxy.size(), "euler_zxy");
  if (!est.flags.empty()) check(est.flags.size(), "flags");
}

// Exact: integer seconds and nanoseconds, no rounding through double.
void append_time_s(fmt::memory_buffer& out, std::int64_t ns) {
  const bool negative = ns < 0;
  // Work in unsigned so that INT64_MIN does not overflow on negation.
  const std::uint64_t mag =
      negative ? ~static_cast<std::uint64_t>(ns) + 1 : static_cast<std::uint64_t>(ns);
  fmt::format_to(std::back_inserter(out), "{}{}.{:09}", negative ? "-" : "", mag / 1'000'000'000,
                 mag % 1'000'000'000);
}

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};

hid_t create_dataset(hid_t file, const char* name, hid_t file_type, std::size_t rows,
                     std::size_t cols, h5::Handle& space_out) {
  const hsize_t dims[2] = {rows, cols};
  space_out = h5::space_handle(H5Screate_simple(cols == 0 ? 1 : 2, dims, nullptr));
  if (!space_out.valid()) return -1;
  return H5Dcreate2(file, name, file_type, space_out.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
}

void write_dataset(const std::string& path, hid_t file, const char* name, hid_t file_type,
                   hid_t mem_type, std::size_t rows, std::size_t cols, const void* data) {
  h5::Handle space;
  h5::Handle dset = h5::dataset_handle(create_dataset(file, name, file_type, rows, cols, space));
  if (!dset.valid() || H5Dwrite(dset.get(), mem_type, h5::kAll, h5::kAll, H5P_DEFAULT, data) < 0) {
    throw IoError(fmt::format("{}: dataset '{}': cannot write{}", path, name, h5::error_suffix()));
  }
}

// Scalar variable-length UTF-8 string, the same kind as BROAD's `info`.
void write_string_attribute(const std::string& path, hid_t file, const char* name,
                            const std::string& value) {
  h5::Handle type = h5::type_handle(H5Tcopy(H5T_C_S1));
  h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
  bool ok = type.valid() && space.valid() && H5Tset_size(type.get(), h5::kVariable) >= 0 &&
            H5Tset_cset(type.get(), H5T_CSET_UTF8) >= 0;
  h5::Handle attr;
  if (ok) {
    attr =
        h5::attr_handle(H5Acreate2(file, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
    const char* text = value.c_str();
    ok = attr.valid() && H5Awrite(attr.get(), type.get(), &text) >= 0;
  }
  if (!ok) {
    throw IoError(
        fmt::format("{}: attribute '{}': cannot write{}", path, name, h5::error_suffix()));
  }
}

}  // namespace

void write_estimates_csv(const std::string& path, const Estimates& est) {
  check_estimates(path, est);
  RemoveOnFailure guard(path);
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "wb"));
  if (!file) throw IoError(fmt::format("{}: cannot create: {}", path, std::strerror(errno)));
  guard.arm();

  const bool has_euler = !est.euler_zxy.empty();
  const bool has_flags = !est.flags.empty();
  fmt::memory_buffer buf;
  auto flush = [&] {
    if (std::fwrite(buf.data(), 1, buf.size(), file.get()) != buf.size()) {
      throw IoError(fmt::format("{}: write failed: {}", path, std::strerror(errno)));
    }
    buf.clear();
  };
  auto out = std::back_inserter(buf);
  fmt::format_to(out, "time_s,qw,qx,qy,qz,yaw_deg,pitch_deg,roll_deg,flags\n");
  for (std::size_t i = 0; i < est.size(); ++i) {
    append_time_s(buf, est.time_ns[i]);
    const Eigen::Vector4d& q = est.quat[i];
    fmt::format_to(out, ",{:.9g},{:.9g},{:.9g},{:.9g}", q[0], q[1], q[2], q[3]);
    if (has_euler) {
      const Eigen::Vector3d& e = est.euler_zxy[i];
      fmt::format_to(out, ",{:.9g},{:.9g},{:.9g}", e[0], e[1], e[2]);
    } else {
      fmt::format_to(out, ",,,");  // absent, not zero: empty cells
    }
    if (has_flags) {
      fmt::format_to(out, ",{}\n", est.flags[i]);
    } else {
      fmt::format_to(out, ",\n");
    }
    if (buf.size() > (1u << 20)) flush();
  }
  flush();
  if (std::fclose(file.release()) != 0) {
    throw IoError(fmt::format("{}: write failed on close: {}", path, std::strerror(errno)));
  }
  guard.commit();
}

void write_estimates_hdf5(const std::string& path, const Estimates& est) {
  check_estimates(path, est);
  const h5::Session session;
  RemoveOnFailure guard(path);
  h5::Handle file =
      h5::file_handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT));
  if (!file.valid()) {
    throw IoError(fmt::format("{}: cannot create HDF5 file{}", path, h5::error_suffix()));
  }
  guard.arm();
  const std::size_t n = est.size();

  write_dataset(path, file.get(), "time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, n, 0,
                est.time_ns.data());

  // Eigen's fixed-size vectors are plain arrays of doubles without padding
  // (Vector4d is 32 bytes, Vector3d 24), so std::vector<Vector?d> is already
  // the row-major N x 4 / N x 3 buffer HDF5 expects.
  static_assert(sizeof(Eigen::Vector4d) == 4 * sizeof(double));
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double));
  write_dataset(path, file.get(), "quat", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 4, est.quat.data());
  if (!est.euler_zxy.empty()) {
    write_dataset(path, file.get(), "euler_zxy_deg", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 3,
                  est.euler_zxy.data());
  }
  if (!est.flags.empty()) {
    write_dataset(path, file.get(), "flags", H5T_STD_U32LE, H5T_NATIVE_UINT32, n, 0,
                  est.flags.data());
  }
  write_string_attribute(path, file.get(), "filter", est.filter);
  write_string_attribute(path, file.get(), "frame", est.frame);

  // Closing flushes; a full disk shows up here.
  if (!file.close()) {
    throw IoError(fmt::format("{}: cannot finish writing{}", path, h5::error_suffix()));
  }
  guard.commit();
}

void write_estimates(const std::string& path, const Estimates& est) {
  switch (file_format(path)) {
    case FileFormat::kCsv:
      return write_estimates_csv(path, est);
    case FileFormat::kHdf5:
      return write_estimates_hdf5(path, est);
    case FileFormat::kUnknown:
      break;
  }
  const std::string ext = lower_extension(path);
  throw IoError(fmt::format("{}: unknown output format '{}'; accepted extensions: .csv, .hdf5, .h5",
                            path, ext));
}

}  // namespace mimu::io
