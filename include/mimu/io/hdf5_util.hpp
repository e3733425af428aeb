// Private helpers for the libhdf5 C API, shared by readers.cpp and writers.cpp.
//
// Every hid_t lives in an H5Handle so that nothing leaks when a check throws
// IoError halfway through a read or write. HDF5 calls are serialised through
// one process-wide lock held by H5Session: libhdf5 is thread-safe only when
// built so (Debian's is, other builds may not be), and the automatic error
// printing we turn off is process-wide state that we restore afterwards.
#pragma once

#include <hdf5.h>

#include <cstddef>
#include <filesystem>
#include <mutex>
#include <string>
#include <system_error>
#include <vector>

namespace mimu::io {

/// Removes a half-written output when a write fails, so that no truncated
/// file is mistaken for a result later. Declared before the file handle (so
/// it runs after the close) and armed once the file exists.
class RemoveOnFailure {
 public:
  explicit RemoveOnFailure(std::string path) : path_(std::move(path)) {}
  ~RemoveOnFailure() {
    if (armed_ && !done_) {
      std::error_code ec;
      std::filesystem::remove(path_, ec);
    }
  }
  RemoveOnFailure(const RemoveOnFailure&) = delete;
  RemoveOnFailure& operator=(const RemoveOnFailure&) = delete;
  void arm() { armed_ = true; }
  void commit() { done_ = true; }

 private:
  std::string path_;
  bool armed_ = false;
  bool done_ = false;
};

}  // namespace mimu::io

namespace mimu::io::h5 {

// H5S_ALL and H5T_VARIABLE are C-style-cast macros, which -Wold-style-cast
// flags at every use; these are the same values.
inline constexpr hid_t kAll = 0;
inline constexpr std::size_t kVariable = static_cast<std::size_t>(-1);

/// Owns one HDF5 identifier and closes it with the matching H5?close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);

  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() { reset(); }

  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) { other.id_ = -1; }
  Handle& operator=(Handle&& other) noexcept;

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

  /// Closes now and reports whether HDF5 accepted the close (a file close
  /// flushes, so a write can still fail here).
  bool close();
  void reset();

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

inline Handle file_handle(hid_t id) {
  return Handle(id, H5Fclose);
}
inline Handle dataset_handle(hid_t id) {
  return Handle(id, H5Dclose);
}
inline Handle space_handle(hid_t id) {
  return Handle(id, H5Sclose);
}
inline Handle type_handle(hid_t id) {
  return Handle(id, H5Tclose);
}
inline Handle attr_handle(hid_t id) {
  return Handle(id, H5Aclose);
}
inline Handle plist_handle(hid_t id) {
  return Handle(id, H5Pclose);
}
inline Handle group_handle(hid_t id) {
  return Handle(id, H5Gclose);
}

/// Scope of one read or write: takes the HDF5 lock, silences HDF5's error
/// printing (we report through IoError instead) and restores it on exit.
class Session {
 public:
  Session();
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

 private:
  std::unique_lock<std::recursive_mutex> lock_;
  H5E_auto2_t old_func_ = nullptr;
  void* old_data_ = nullptr;
};

/// The most specific message on HDF5's current error stack (e.g. "truncated
/// file: eof = 1024, ..."), or "" when the stack is empty.
std::string last_error();

/// " (<last_error()>)" or "" — for appending to our own messages.
std::string error_suffix();

/// Dimensions of a dataspace; empty for a scalar.
std::vector<hsize_t> extent(hid_t space);

/// "100 x 4", "100", or "a scalar".
std::string describe_extent(const std::vector<hsize_t>& dims);

/// "integer", "floating-point", "string", "enum", ... for messages.
std::string describe_class(H5T_class_t cls);

}  // namespace mimu::io::h5
