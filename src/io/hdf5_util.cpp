#include "mimu/io/hdf5_util.hpp"

#include <fmt/format.h>

namespace mimu::io::h5 {

Handle& Handle::operator=(Handle&& other) noexcept {
  if (this != &other) {
    reset();
    id_ = other.id_;
    closer_ = other.closer_;
    other.id_ = -1;
  }
  return *this;
}

bool Handle::close() {
  if (id_ < 0) return true;
  const herr_t status = closer_(id_);
  id_ = -1;
  return status >= 0;
}

void Handle::reset() {
  close();
}

namespace {

// One lock for all HDF5 use in this library. Recursive so a helper that opens
// its own Session inside another (e.g. a writer that reads back) cannot
// deadlock.
std::recursive_mutex& hdf5_mutex() {
  static std::recursive_mutex m;
  return m;
}

herr_t keep_innermost(unsigned n, const H5E_error2_t* err, void* client) {
  // Walking upward, n == 0 is the most specific entry: where HDF5 first
  // detected the problem, which is the useful part ("truncated file", ...).
  if (n == 0 && err != nullptr && err->desc != nullptr) {
    *static_cast<std::string*>(client) = err->desc;
  }
  return 0;
}

}  // namespace

Session::Session() : lock_(hdf5_mutex()) {
  H5Eget_auto2(H5E_DEFAULT, &old_func_, &old_data_);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

Session::~Session() {
  H5Eset_auto2(H5E_DEFAULT, old_func_, old_data_);
}

std::string last_error() {
  std::string msg;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, keep_innermost, &msg);
  return msg;
}

std::string error_suffix() {
  const std::string msg = last_error();
  return msg.empty() ? std::string() : fmt::format(" ({})", msg);
}

std::vector<hsize_t> extent(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  if (rank <= 0) return {};
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return dims;
}

std::string describe_extent(const std::vector<hsize_t>& dims) {
  if (dims.empty()) return "a scalar";
  std::string out;
  for (std::size_t i = 0; i < dims.size(); ++i) {
    if (i > 0) out += " x ";
    out += std::to_string(dims[i]);
  }
  return out;
}

std::string describe_class(H5T_class_t cls) {
  switch (cls) {
    case H5T_INTEGER:
      return "integer";
    case H5T_FLOAT:
      return "floating-point";
    case H5T_STRING:
      return "string";
    case H5T_BITFIELD:
      return "bitfield";
    case H5T_OPAQUE:
      return "opaque";
    case H5T_COMPOUND:
      return "compound";
    case H5T_REFERENCE:
      return "reference";
    case H5T_ENUM:
      return "enum";
    case H5T_VLEN:
      return "variable-length";
    case H5T_ARRAY:
      return "array";
    default:
      return "unknown-type";
  }
}

}  // namespace mimu::io::h5
