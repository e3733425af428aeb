#include "mimu/io/readers.hpp"

#include "mimu/io/file_format.hpp"

#include <fmt/format.h>

#include <fmt/ranges.h>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string_view>
#include <system_error>
#include <utility>

#include "mimu/io/hdf5_util.hpp"

namespace mimu::io {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Median of the steps between consecutive timestamps. The median, not the
// mean, so that a few dropped samples or a pause do not shift the nominal rate.
double median_step_ns(const std::vector<std::int64_t>& t) {
  std::vector<double> steps(t.size() - 1);
  for (std::size_t i = 1; i < t.size(); ++i) {
    // Callers ensure t increases, so the true step is positive and below
    // 2^64: unsigned subtraction gives it exactly where int64 could overflow.
    steps[i - 1] = static_cast<double>(static_cast<std::uint64_t>(t[i]) -
                                       static_cast<std::uint64_t>(t[i - 1]));
  }
  const std::size_t mid = steps.size() / 2;
  std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(mid), steps.end());
  const double upper = steps[mid];
  if (steps.size() % 2 == 1) return upper;
  const double lower =
      *std::max_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

std::vector<std::int64_t> times_from_rate(std::size_t n, double rate_hz) {
  std::vector<std::int64_t> t(n);
  const double step_ns = 1e9 / rate_hz;
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = std::llround(static_cast<double>(i) * step_ns);
  }
  return t;
}

// ---------------------------------------------------------------------------
// HDF5

// One open BROAD file plus the path for messages. All checks throw IoError
// "<path>: dataset '<name>': <what>".
class Hdf5Reader {
 public:
  explicit Hdf5Reader(const std::string& path) : path_(path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) fail_file("no such file");
    if (std::filesystem::is_directory(path, ec)) fail_file("is a directory, not an HDF5 file");
    // Permissions and the like, reported as the OS sees them rather than as
    // a vague HDF5 open failure.
    if (std::FILE* probe = std::fopen(path.c_str(), "rb")) {
      std::fclose(probe);
    } else {
      fail_file(fmt::format("cannot open: {}", std::strerror(errno)));
    }
    // H5Fis_hdf5 tells "not HDF5 at all" apart from "HDF5 but damaged".
    const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
    if (is_hdf5 == 0) fail_file("not an HDF5 file (no HDF5 signature)");
    file_ = h5::file_handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
    if (!file_.valid()) {
      const std::string first = h5::error_suffix();
      // A hub recording still being written, or whose writer was killed, is
      // marked as open for SWMR writing; SWMR-read access opens it (and sees
      // every row up to the writer's last flush).
      file_ =
          h5::file_handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, H5P_DEFAULT));
      if (!file_.valid())
        fail_file(fmt::format("cannot open as HDF5 (truncated or corrupt?){}", first));
    }
    root_ = h5::group_handle(H5Gopen2(file_.get(), "/", H5P_DEFAULT));
    if (!root_.valid()) fail_file(fmt::format("cannot open the root group{}", h5::error_suffix()));
  }

  /// Reads from group `group` instead of the root from now on (a hub
  /// recording's node); messages then name "<group>/<dataset>".
  void enter_group(const std::string& group) {
    const htri_t e = H5Lexists(root_.get(), group.c_str(), H5P_DEFAULT);
    if (e <= 0) fail_file(fmt::format("no group '{}'", group));
    h5::Handle g = h5::group_handle(H5Gopen2(root_.get(), group.c_str(), H5P_DEFAULT));
    if (!g.valid()) fail_file(fmt::format("cannot open group '{}'{}", group, h5::error_suffix()));
    root_ = std::move(g);
    prefix_ = group + "/";
  }

  [[noreturn]] void fail_file(const std::string& what) const {
    throw IoError(fmt::format("{}: {}", path_, what));
  }
  [[noreturn]] void fail(const std::string& name, const std::string& what) const {
    throw IoError(fmt::format("{}: dataset '{}{}': {}", path_, prefix_, name, what));
  }
  [[noreturn]] void fail_attr(const std::string& name, const std::string& what) const {
    throw IoError(fmt::format("{}: attribute '{}{}': {}", path_, prefix_, name, what));
  }

  bool has_dataset(const std::string& name) const {
    const htri_t e = H5Lexists(root_.get(), name.c_str(), H5P_DEFAULT);
    if (e < 0) fail(name, fmt::format("cannot look it up{}", h5::error_suffix()));
    return e > 0;
  }

  bool has_attribute(const std::string& name) const {
    const htri_t e = H5Aexists(root_.get(), name.c_str());
    if (e < 0) fail_attr(name, fmt::format("cannot look it up{}", h5::error_suffix()));
    return e > 0;
  }

  struct Dataset {
    std::string name;
    h5::Handle id;
    H5T_class_t cls = H5T_NO_CLASS;
    std::vector<hsize_t> dims;
    hsize_t rows() const { return dims.empty() ? 0 : dims[0]; }
  };

  Dataset open(const std::string& name) const {
    if (!has_dataset(name)) fail(name, "not found (it is required)");
    Dataset d;
    d.name = name;
    d.id = h5::dataset_handle(H5Dopen2(root_.get(), name.c_str(), H5P_DEFAULT));
    if (!d.id.valid()) fail(name, fmt::format("cannot open{}", h5::error_suffix()));
    h5::Handle type = h5::type_handle(H5Dget_type(d.id.get()));
    h5::Handle space = h5::space_handle(H5Dget_space(d.id.get()));
    if (!type.valid() || !space.valid()) {
      fail(name, fmt::format("cannot read its type or shape{}", h5::error_suffix()));
    }
    d.cls = H5Tget_class(type.get());
    if (H5Sget_simple_extent_type(space.get()) == H5S_NULL) fail(name, "has no dataspace (empty)");
    d.dims = h5::extent(space.get());
    return d;
  }

  // Checks the shape "N x cols" (cols == 0: rank 1, "N"). expected_rows == 0
  // accepts any N > 0; otherwise N must match the length of `ref_name`.
  void check_shape(const Dataset& d, hsize_t cols, hsize_t expected_rows,
                   const std::string& ref_name) const {
    const std::size_t rank = cols == 0 ? 1 : 2;
    const bool ok = d.dims.size() == rank && (cols == 0 || d.dims[1] == cols);
    if (!ok) {
      const std::string want = cols == 0 ? "N" : fmt::format("N x {}", cols);
      fail(d.name, fmt::format("expected shape {}, found {}", want, h5::describe_extent(d.dims)));
    }
    if (d.rows() == 0) fail(d.name, "has no samples (0 rows)");
    if (expected_rows != 0 && d.rows() != expected_rows) {
      fail(d.name, fmt::format("has {} rows, but '{}' has {}: all datasets must have the same "
                               "number of samples",
                               d.rows(), ref_name, expected_rows));
    }
  }

  void check_class(const Dataset& d, std::initializer_list<H5T_class_t> allowed,
                   const char* want) const {
    if (std::find(allowed.begin(), allowed.end(), d.cls) == allowed.end()) {
      fail(d.name, fmt::format("expected {} data, found {}", want, h5::describe_class(d.cls)));
    }
  }

  // One H5Dread of the whole dataset, converted by HDF5 to `mem_type`.
  template <typename T>
  std::vector<T> read_all(const Dataset& d, hid_t mem_type) const {
    hsize_t count = 1;
    for (hsize_t n : d.dims) {
      // A corrupt header can announce an absurd extent; refuse it instead of
      // overflowing the product or ending in bad_alloc (2^31 values = 16 GiB).
      if (n != 0 && count > (hsize_t{1} << 31) / n) fail(d.name, "is implausibly large");
      count *= n;
    }
    check_fits_file(d, count);
    std::vector<T> buf(static_cast<std::size_t>(count));
    if (H5Dread(d.id.get(), mem_type, h5::kAll, h5::kAll, H5P_DEFAULT, buf.data()) < 0) {
      fail(d.name,
           fmt::format("cannot read the data (truncated or corrupt file?){}", h5::error_suffix()));
    }
    return buf;
  }

  // A dataset cannot hold more values than its file has room for, so a tiny
  // file whose header claims billions of values is refused before anything
  // is allocated. The bound allows for compression: deflate, the strongest
  // filter HDF5 ships, reaches at most about 1032:1 (J. Gailly and M. Adler,
  // zlib technical details, https://zlib.net/zlib_tech.html).
  void check_fits_file(const Dataset& d, hsize_t count) const {
    constexpr std::uint64_t kMaxCompression = 1032;
    std::error_code ec;
    const std::uint64_t file_bytes = std::filesystem::file_size(path_, ec);
    if (ec) fail_file(fmt::format("cannot read its size: {}", ec.message()));
    h5::Handle type = h5::type_handle(H5Dget_type(d.id.get()));
    const std::size_t value_bytes = type.valid() ? H5Tget_size(type.get()) : 0;
    if (value_bytes == 0) fail(d.name, fmt::format("has no value size{}", h5::error_suffix()));
    const long double claimed = static_cast<long double>(count) * value_bytes;
    const long double room = static_cast<long double>(file_bytes) * kMaxCompression;
    if (claimed > room) {
      fail(d.name, fmt::format("claims {} values of {} bytes ({}), more than the {} byte file "
                               "can hold even compressed (truncated or corrupt file?)",
                               count, value_bytes, h5::describe_extent(d.dims), file_bytes));
    }
  }

  // Float N x Cols into Eigen rows. HDF5 converts float32 to double for us.
  template <int Cols>
  std::vector<Eigen::Matrix<double, Cols, 1>> read_rows(const std::string& name,
                                                        hsize_t expected_rows,
                                                        const std::string& ref_name) const {
    const Dataset d = open(name);
    check_shape(d, Cols, expected_rows, ref_name);
    check_class(d, {H5T_FLOAT}, "floating-point");
    const std::vector<double> flat = read_all<double>(d, H5T_NATIVE_DOUBLE);
    std::vector<Eigen::Matrix<double, Cols, 1>> out(static_cast<std::size_t>(d.rows()));
    for (std::size_t i = 0; i < out.size(); ++i) {
      out[i] = Eigen::Map<const Eigen::Matrix<double, Cols, 1>>(flat.data() + i * Cols);
    }
    return out;
  }

  void check_finite(const std::string& name, const std::vector<Eigen::Vector3d>& rows) const {
    for (std::size_t i = 0; i < rows.size(); ++i) {
      if (!rows[i].allFinite()) fail(name, fmt::format("row {} is not finite (NaN or inf)", i));
    }
  }

  // `movement`: enum (h5py's bool), or any integer type. Read into int64 so
  // that no value is clipped before we check it is 0 or 1.
  std::vector<std::uint8_t> read_movement(hsize_t n, const std::string& ref_name) const {
    const Dataset d = open("movement");
    check_shape(d, 0, n, ref_name);
    check_class(d, {H5T_ENUM, H5T_INTEGER}, "bool, enum or integer");
    std::vector<std::int64_t> v(static_cast<std::size_t>(n));
    if (H5Dread(d.id.get(), H5T_NATIVE_INT64, h5::kAll, h5::kAll, H5P_DEFAULT, v.data()) < 0) {
      if (d.cls != H5T_ENUM) {
        fail(d.name, fmt::format("cannot read the data (truncated or corrupt file?){}",
                                 h5::error_suffix()));
      }
      v = read_enum_via_base(d);
    }
    std::vector<std::uint8_t> out(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i] != 0 && v[i] != 1) {
        fail(d.name, fmt::format("value {} at row {} is not 0 or 1", v[i], i));
      }
      out[i] = static_cast<std::uint8_t>(v[i]);
    }
    return out;
  }

  // Fallback for HDF5 builds without enum-to-integer conversion: read the raw
  // enum values in their native base type, then convert the buffer in place.
  std::vector<std::int64_t> read_enum_via_base(const Dataset& d) const {
    h5::Handle ftype = h5::type_handle(H5Dget_type(d.id.get()));
    h5::Handle mtype = h5::type_handle(H5Tget_native_type(ftype.get(), H5T_DIR_ASCEND));
    h5::Handle base = h5::type_handle(mtype.valid() ? H5Tget_super(mtype.get()) : -1);
    if (!base.valid()) fail(d.name, fmt::format("cannot read the enum type{}", h5::error_suffix()));
    const std::size_t n = static_cast<std::size_t>(d.rows());
    // int64 slots are at least as wide as the base type, so conversion in
    // place fits.
    std::vector<std::int64_t> v(n);
    if (H5Dread(d.id.get(), mtype.get(), h5::kAll, h5::kAll, H5P_DEFAULT, v.data()) < 0 ||
        H5Tconvert(base.get(), H5T_NATIVE_INT64, n, v.data(), nullptr, H5P_DEFAULT) < 0) {
      fail(d.name, fmt::format("cannot read the data{}", h5::error_suffix()));
    }
    return v;
  }

  // Optional time column: `time_ns` (integer ns) or `time_s` (float s).
  std::optional<std::vector<std::int64_t>> read_time(hsize_t n, const std::string& ref_name) const {
    std::vector<std::int64_t> t;
    std::string name;
    if (has_dataset("time_ns")) {
      name = "time_ns";
      const Dataset d = open(name);
      check_shape(d, 0, n, ref_name);
      check_class(d, {H5T_INTEGER}, "integer (int64 nanoseconds)");
      t = read_all<std::int64_t>(d, H5T_NATIVE_INT64);
    } else if (has_dataset("time_s")) {
      name = "time_s";
      const Dataset d = open(name);
      check_shape(d, 0, n, ref_name);
      check_class(d, {H5T_FLOAT}, "floating-point (seconds)");
      const std::vector<double> s = read_all<double>(d, H5T_NATIVE_DOUBLE);
      t.resize(s.size());
      for (std::size_t i = 0; i < s.size(); ++i) {
        // 9.2e9 s is where int64 nanoseconds overflow.
        if (!std::isfinite(s[i]) || std::abs(s[i]) > 9.2e9) {
          fail(name, fmt::format("value {} at row {} is not a usable time", s[i], i));
        }
        t[i] = std::llround(s[i] * 1e9);
      }
    } else {
      return std::nullopt;
    }
    for (std::size_t i = 1; i < t.size(); ++i) {
      if (t[i] <= t[i - 1]) {
        fail(name, fmt::format("time does not increase at row {} ({} ns after {} ns)", i, t[i],
                               t[i - 1]));
      }
    }
    return t;
  }

  // Scalar numeric attribute on the root group.
  double read_double_attribute(const std::string& name) const {
    h5::Handle attr = h5::attr_handle(H5Aopen(root_.get(), name.c_str(), H5P_DEFAULT));
    if (!attr.valid()) fail_attr(name, fmt::format("cannot open{}", h5::error_suffix()));
    h5::Handle type = h5::type_handle(H5Aget_type(attr.get()));
    h5::Handle space = h5::space_handle(H5Aget_space(attr.get()));
    if (!type.valid() || !space.valid()) {
      fail_attr(name, fmt::format("cannot read its type or shape{}", h5::error_suffix()));
    }
    const H5T_class_t cls = H5Tget_class(type.get());
    if (cls != H5T_FLOAT && cls != H5T_INTEGER) {
      fail_attr(name, fmt::format("expected a number, found {}", h5::describe_class(cls)));
    }
    if (H5Sget_simple_extent_npoints(space.get()) != 1) {
      fail_attr(name, fmt::format("expected a scalar, found {}",
                                  h5::describe_extent(h5::extent(space.get()))));
    }
    double value = 0.0;
    if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
      fail_attr(name, fmt::format("cannot read{}", h5::error_suffix()));
    }
    return value;
  }

  // Text attribute, variable-length (h5py's default) or fixed-length.
  std::string read_string_attribute(const std::string& name) const {
    h5::Handle attr = h5::attr_handle(H5Aopen(root_.get(), name.c_str(), H5P_DEFAULT));
    if (!attr.valid()) fail_attr(name, fmt::format("cannot open{}", h5::error_suffix()));
    h5::Handle ftype = h5::type_handle(H5Aget_type(attr.get()));
    h5::Handle space = h5::space_handle(H5Aget_space(attr.get()));
    if (!ftype.valid() || !space.valid()) {
      fail_attr(name, fmt::format("cannot read its type or shape{}", h5::error_suffix()));
    }
    const H5T_class_t cls = H5Tget_class(ftype.get());
    if (cls != H5T_STRING) {
      fail_attr(name, fmt::format("expected a string, found {}", h5::describe_class(cls)));
    }
    if (H5Sget_simple_extent_npoints(space.get()) != 1) {
      fail_attr(name, fmt::format("expected a single string, found {}",
                                  h5::describe_extent(h5::extent(space.get()))));
    }
    h5::Handle mtype = h5::type_handle(H5Tcopy(H5T_C_S1));
    H5Tset_cset(mtype.get(), H5Tget_cset(ftype.get()));
    if (H5Tis_variable_str(ftype.get()) > 0) {
      H5Tset_size(mtype.get(), h5::kVariable);
      char* text = nullptr;
      if (H5Aread(attr.get(), mtype.get(), &text) < 0) {
        fail_attr(name, fmt::format("cannot read{}", h5::error_suffix()));
      }
      std::string out = text != nullptr ? std::string(text) : std::string();
      H5free_memory(text);
      return out;
    }
    const std::size_t size = H5Tget_size(ftype.get());
    std::string buf(size + 1, '\0');
    H5Tset_size(mtype.get(), size + 1);
    H5Tset_strpad(mtype.get(), H5T_STR_NULLTERM);
    if (H5Aread(attr.get(), mtype.get(), buf.data()) < 0) {
      fail_attr(name, fmt::format("cannot read{}", h5::error_suffix()));
    }
    buf.resize(std::strlen(buf.c_str()));
    return buf;
  }

 private:
  std::string path_;
  h5::Handle file_;
  h5::Handle root_;     // declared after file_, so closed before it
  std::string prefix_;  // "" or "<group>/" for messages
};

// ---------------------------------------------------------------------------
// CSV

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
    s.remove_suffix(1);
  }
  return s;
}

void split_cells(std::string_view line, std::vector<std::string_view>& cells) {
  cells.clear();
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      cells.push_back(trim(line.substr(start)));
      return;
    }
    cells.push_back(trim(line.substr(start, comma - start)));
    start = comma + 1;
  }
}

// Whole-cell parse; accepts a leading '+' (from_chars does not) and "nan".
bool parse_double(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

bool parse_int64(std::string_view s, std::int64_t& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// Seconds to integer nanoseconds. Plain decimals ("12.345678901") are
// converted digit by digit so that nanosecond timestamps survive exactly
// (a double holds only ~16 digits, too few for epoch times in ns); other forms
// ("1.5e3") go through double.
bool parse_seconds_ns(std::string_view s, std::int64_t& out) {
  std::string_view rest = s;
  bool negative = false;
  if (!rest.empty() && (rest.front() == '+' || rest.front() == '-')) {
    negative = rest.front() == '-';
    rest.remove_prefix(1);
  }
  auto is_digit = [](char c) { return c >= '0' && c <= '9'; };
  std::size_t i = 0;
  std::int64_t whole = 0;
  // Ten digits of whole seconds at most: int64 nanoseconds end at ~9.2e9 s.
  while (i < rest.size() && is_digit(rest[i]) && i < 10) {
    whole = whole * 10 + (rest[i] - '0');
    ++i;
  }
  const std::size_t whole_digits = i;
  std::int64_t frac = 0;
  std::size_t frac_digits = 0;
  bool round_up = false;
  if (i < rest.size() && rest[i] == '.') {
    ++i;
    while (i < rest.size() && is_digit(rest[i])) {
      if (frac_digits < 9) {
        frac = frac * 10 + (rest[i] - '0');
      } else if (frac_digits == 9) {
        round_up = rest[i] >= '5';
      }
      ++frac_digits;
      ++i;
    }
  }
  if (i == rest.size() && whole_digits + frac_digits > 0) {
    if (whole > 9'223'372'035) return false;  // checked before multiplying: no overflow
    for (std::size_t k = frac_digits; k < 9; ++k) frac *= 10;
    const std::int64_t ns = whole * 1'000'000'000 + frac + (round_up ? 1 : 0);
    out = negative ? -ns : ns;
    return true;
  }
  double sec = 0.0;
  if (!parse_double(s, sec) || !std::isfinite(sec) || std::abs(sec) > 9.2e9) return false;
  out = std::llround(sec * 1e9);
  return true;
}

struct CsvColumns {
  std::optional<std::size_t> time_s, time_ns, movement;
  std::optional<std::size_t> gyr[3], acc[3], mag[3], ref[4];
};

class CsvReader {
 public:
  explicit CsvReader(const std::string& path) : path_(path) {}

  Recording read() {
    load();
    Recording rec;
    rec.source = path_;
    std::size_t pos = 0;
    std::size_t line_no = 0;
    std::string_view line;
    std::vector<std::string_view> cells;
    bool have_header = false;
    std::size_t ncells = 0;
    std::int64_t prev_t = 0;
    while (next_line(pos, line_no, line)) {
      if (!have_header) {
        split_cells(line, cells);
        parse_header(cells, line_no);
        ncells = cells.size();
        have_header = true;
        continue;
      }
      split_cells(line, cells);
      if (cells.size() != ncells) {
        fail(line_no,
             fmt::format("expected {} cells as in the header, found {}", ncells, cells.size()));
      }
      parse_row(cells, line_no, rec);
      const std::int64_t t = rec.time_ns.back();
      if (rec.time_ns.size() > 1 && t <= prev_t) {
        fail_cell(line_no, time_name(),
                  fmt::format("time does not increase ({} ns after {} ns)", t, prev_t));
      }
      prev_t = t;
    }
    if (!have_header) throw IoError(fmt::format("{}: empty file (expected a header row)", path_));
    if (rec.gyr.empty()) throw IoError(fmt::format("{}: no data rows after the header", path_));
    if (rec.size() < 2) {
      throw IoError(fmt::format(
          "{}: only one data row; need at least two to derive the sampling rate", path_));
    }
    rec.sampling_rate_hz = 1e9 / median_step_ns(rec.time_ns);
    return rec;
  }

 private:
  [[noreturn]] void fail(std::size_t line_no, const std::string& what) const {
    throw IoError(fmt::format("{}:{}: {}", path_, line_no, what));
  }
  [[noreturn]] void fail_cell(std::size_t line_no, std::string_view column,
                              const std::string& what) const {
    throw IoError(fmt::format("{}:{}: column '{}': {}", path_, line_no, column, what));
  }

  void load() {
    std::error_code ec;
    if (std::filesystem::is_directory(path_, ec)) {
      throw IoError(fmt::format("{}: is a directory, not a CSV file", path_));
    }
    std::ifstream in(path_, std::ios::binary);
    if (!in) throw IoError(fmt::format("{}: cannot open: {}", path_, std::strerror(errno)));
    std::ostringstream ss;
    ss << in.rdbuf();
    if (in.bad()) throw IoError(fmt::format("{}: read error", path_));
    text_ = std::move(ss).str();
    // A UTF-8 byte order mark (spreadsheet exports) would glue onto the first
    // column name.
    if (text_.rfind("\xEF\xBB\xBF", 0) == 0) text_.erase(0, 3);
  }

  // Next line that is neither blank nor a '#' comment; line_no counts every
  // physical line so that messages point at the right one.
  bool next_line(std::size_t& pos, std::size_t& line_no, std::string_view& line) const {
    const std::string_view all(text_);
    while (pos < all.size()) {
      std::size_t end = all.find('\n', pos);
      if (end == std::string_view::npos) end = all.size();
      line = all.substr(pos, end - pos);
      pos = end + 1;
      ++line_no;
      const std::string_view t = trim(line);
      if (t.empty() || t.front() == '#') continue;
      line = t;
      return true;
    }
    return false;
  }

  void parse_header(const std::vector<std::string_view>& names, std::size_t line_no) {
    auto bind = [&](std::string_view name, std::optional<std::size_t>& slot, std::size_t idx) {
      if (slot) fail_cell(line_no, name, "appears twice in the header");
      slot = idx;
    };
    static constexpr const char* kGyr[3] = {"gyr_x", "gyr_y", "gyr_z"};
    static constexpr const char* kAcc[3] = {"acc_x", "acc_y", "acc_z"};
    static constexpr const char* kMag[3] = {"mag_x", "mag_y", "mag_z"};
    static constexpr const char* kRef[4] = {"ref_w", "ref_x", "ref_y", "ref_z"};
    for (std::size_t i = 0; i < names.size(); ++i) {
      const std::string_view n = names[i];
      if (n == "time_s") bind(n, cols_.time_s, i);
      if (n == "time_ns") bind(n, cols_.time_ns, i);
      if (n == "movement") bind(n, cols_.movement, i);
      for (int k = 0; k < 3; ++k) {
        if (n == kGyr[k]) bind(n, cols_.gyr[k], i);
        if (n == kAcc[k]) bind(n, cols_.acc[k], i);
        if (n == kMag[k]) bind(n, cols_.mag[k], i);
      }
      for (int k = 0; k < 4; ++k) {
        if (n == kRef[k]) bind(n, cols_.ref[k], i);
      }
    }
    if (!cols_.time_s && !cols_.time_ns) {
      fail(line_no, "missing required column 'time_s' or 'time_ns'");
    }
    for (int k = 0; k < 3; ++k) {
      if (!cols_.gyr[k]) fail(line_no, fmt::format("missing required column '{}'", kGyr[k]));
      if (!cols_.acc[k]) fail(line_no, fmt::format("missing required column '{}'", kAcc[k]));
    }
    // Optional groups are all-or-nothing: a half magnetometer is a mistake.
    auto check_group = [&](const auto& slots, const char* const* group_names, int count,
                           const char* group) {
      int present = 0;
      for (int k = 0; k < count; ++k) present += slots[k] ? 1 : 0;
      if (present == 0 || present == count) return;
      for (int k = 0; k < count; ++k) {
        if (!slots[k]) {
          fail(line_no, fmt::format("missing column '{}': give all {} columns or none",
                                    group_names[k], group));
        }
      }
    };
    check_group(cols_.mag, kMag, 3, "mag_x,mag_y,mag_z");
    check_group(cols_.ref, kRef, 4, "ref_w,ref_x,ref_y,ref_z");
    has_mag_ = cols_.mag[0].has_value();
    has_ref_ = cols_.ref[0].has_value();
  }

  std::string_view time_name() const { return cols_.time_ns ? "time_ns" : "time_s"; }

  double required_number(const std::vector<std::string_view>& cells, std::size_t idx,
                         std::string_view name, std::size_t line_no) const {
    const std::string_view c = cells[idx];
    if (c.empty()) fail_cell(line_no, name, "empty cell (a value is required)");
    double v = 0.0;
    if (!parse_double(c, v)) fail_cell(line_no, name, fmt::format("'{}' is not a number", c));
    if (!std::isfinite(v)) fail_cell(line_no, name, fmt::format("'{}' is not finite", c));
    return v;
  }

  // Empty or "nan" means "no value here".
  double optional_number(const std::vector<std::string_view>& cells, std::size_t idx,
                         std::string_view name, std::size_t line_no) const {
    const std::string_view c = cells[idx];
    if (c.empty()) return kNaN;
    double v = 0.0;
    if (!parse_double(c, v)) fail_cell(line_no, name, fmt::format("'{}' is not a number", c));
    if (std::isinf(v)) fail_cell(line_no, name, fmt::format("'{}' is not finite", c));
    return v;
  }

  void parse_row(const std::vector<std::string_view>& cells, std::size_t line_no,
                 Recording& rec) const {
    std::int64_t t = 0;
    if (cols_.time_ns) {
      const std::string_view c = cells[*cols_.time_ns];
      if (!parse_int64(c, t)) {
        fail_cell(line_no, "time_ns", fmt::format("'{}' is not an integer (nanoseconds)", c));
      }
    } else {
      const std::string_view c = cells[*cols_.time_s];
      if (!parse_seconds_ns(c, t)) {
        fail_cell(line_no, "time_s", fmt::format("'{}' is not a number", c));
      }
    }
    rec.time_ns.push_back(t);

    static constexpr const char* kGyr[3] = {"gyr_x", "gyr_y", "gyr_z"};
    static constexpr const char* kAcc[3] = {"acc_x", "acc_y", "acc_z"};
    static constexpr const char* kMag[3] = {"mag_x", "mag_y", "mag_z"};
    static constexpr const char* kRef[4] = {"ref_w", "ref_x", "ref_y", "ref_z"};
    Eigen::Vector3d g, a, m = Eigen::Vector3d::Constant(kNaN);
    for (int k = 0; k < 3; ++k) {
      g[k] = required_number(cells, *cols_.gyr[k], kGyr[k], line_no);
      a[k] = required_number(cells, *cols_.acc[k], kAcc[k], line_no);
    }
    if (has_mag_) {
      for (int k = 0; k < 3; ++k) m[k] = optional_number(cells, *cols_.mag[k], kMag[k], line_no);
      // A sample is all three axes or nothing.
      if (m.hasNaN()) m.setConstant(kNaN);
    }
    rec.gyr.push_back(g);
    rec.acc.push_back(a);
    rec.mag.push_back(m);
    if (has_ref_) {
      Eigen::Vector4d q;
      for (int k = 0; k < 4; ++k) q[k] = optional_number(cells, *cols_.ref[k], kRef[k], line_no);
      if (q.hasNaN()) q.setConstant(kNaN);  // occluded
      rec.ref_quat.push_back(q);
    }
    if (cols_.movement) {
      const std::string_view c = cells[*cols_.movement];
      if (c != "0" && c != "1")
        fail_cell(line_no, "movement", fmt::format("'{}' is not 0 or 1", c));
      rec.movement.push_back(c == "1" ? 1 : 0);
    }
  }

  std::string path_;
  std::string text_;
  CsvColumns cols_;
  bool has_mag_ = false;
  bool has_ref_ = false;
};

// "rec.hdf5#pelvis" or "rec.hdf5#2": a hub recording's node, by group name
// or index. Split only when the whole string is not itself an existing file.
std::pair<std::string, std::string> split_node_selector(const std::string& path) {
  const std::size_t hash = path.rfind('#');
  std::error_code ec;
  if (hash == std::string::npos || std::filesystem::exists(path, ec)) return {path, ""};
  return {path.substr(0, hash), path.substr(hash + 1)};
}

// The node group a selector names in a hub recording (default: the first).
std::string pick_node(const Hdf5Reader& f, const std::string& file, const std::string& selector) {
  std::vector<std::string> nodes;
  try {
    nodes = nlohmann::json::parse(f.read_string_attribute("nodes")).get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    f.fail_attr("nodes", fmt::format("not a JSON list of node names ({})", e.what()));
  }
  if (nodes.empty()) f.fail_attr("nodes", "the recording has no nodes");
  if (selector.empty()) return nodes.front();
  for (const auto& n : nodes)
    if (n == selector) return n;
  std::size_t index = 0;
  const auto [end, err] =
      std::from_chars(selector.data(), selector.data() + selector.size(), index);
  if (err == std::errc() && end == selector.data() + selector.size() && index < nodes.size())
    return nodes[index];
  throw IoError(
      fmt::format("{}: no node '{}' in this hub recording; nodes: {} (or an index "
                  "0..{})",
                  file, selector, fmt::join(nodes, ", "), nodes.size() - 1));
}

}  // namespace

bool is_hub_recording(const std::string& path) {
  const h5::Session session;
  const Hdf5Reader f(split_node_selector(path).first);
  return f.has_attribute("format") && f.read_string_attribute("format") == "mimu-hub-recording";
}

std::vector<std::string> hub_recording_nodes(const std::string& path) {
  const h5::Session session;
  const std::string file = split_node_selector(path).first;
  const Hdf5Reader f(file);
  if (!f.has_attribute("format") || f.read_string_attribute("format") != "mimu-hub-recording")
    f.fail_file("not a mimu hub recording (no root attribute format = 'mimu-hub-recording')");
  return nlohmann::json::parse(f.read_string_attribute("nodes")).get<std::vector<std::string>>();
}

Recording read_broad_hdf5(const std::string& path_and_node) {
  const h5::Session session;
  const auto [path, selector] = split_node_selector(path_and_node);
  Hdf5Reader f(path);
  Recording rec;
  rec.source = path_and_node;
  const bool hub =
      f.has_attribute("format") && f.read_string_attribute("format") == "mimu-hub-recording";
  if (hub) {
    f.enter_group(pick_node(f, path, selector));
  } else if (!selector.empty()) {
    f.fail_file(
        fmt::format("'#{}' selects a node, but this is not a hub recording (a BROAD file "
                    "holds one node)",
                    selector));
  }

  rec.gyr = f.read_rows<3>("imu_gyr", 0, "");
  const hsize_t n = rec.gyr.size();
  f.check_finite("imu_gyr", rec.gyr);
  rec.acc = f.read_rows<3>("imu_acc", n, "imu_gyr");
  f.check_finite("imu_acc", rec.acc);
  if (f.has_dataset("imu_mag")) {
    rec.mag = f.read_rows<3>("imu_mag", n, "imu_gyr");
  } else {
    rec.mag.assign(n, Eigen::Vector3d::Constant(kNaN));
  }
  if (f.has_dataset("opt_quat")) rec.ref_quat = f.read_rows<4>("opt_quat", n, "imu_gyr");
  if (f.has_dataset("movement")) rec.movement = f.read_movement(n, "imu_gyr");

  std::optional<std::vector<std::int64_t>> time = f.read_time(n, "imu_gyr");
  if (f.has_attribute("sampling_rate")) {
    // The nominal rate wins over the timestamps when both are there.
    rec.sampling_rate_hz = f.read_double_attribute("sampling_rate");
    if (!std::isfinite(rec.sampling_rate_hz) || rec.sampling_rate_hz <= 0.0) {
      f.fail_attr("sampling_rate", fmt::format("must be a positive finite rate in Hz, found {}",
                                               rec.sampling_rate_hz));
    }
  } else if (time) {
    if (n < 2) {
      f.fail_file("attribute 'sampling_rate' is missing and one sample cannot give a rate");
    }
    rec.sampling_rate_hz = 1e9 / median_step_ns(*time);
  } else {
    f.fail_attr("sampling_rate",
                "missing (and no 'time_ns' or 'time_s' dataset to derive the rate from)");
  }
  if (!time && static_cast<double>(n - 1) * 1e9 / rec.sampling_rate_hz > 9.2e18) {
    f.fail_attr("sampling_rate", fmt::format("{} Hz is too low: {} samples overflow int64 "
                                             "nanosecond timestamps",
                                             rec.sampling_rate_hz, n));
  }
  rec.time_ns = time ? std::move(*time) : times_from_rate(n, rec.sampling_rate_hz);

  if (f.has_attribute("info")) rec.info = f.read_string_attribute("info");
  return rec;
}

Recording read_csv(const std::string& path) {
  return CsvReader(path).read();
}

Recording read_recording(const std::string& path) {
  switch (file_format(split_node_selector(path).first)) {
    case FileFormat::kHdf5:
      return read_broad_hdf5(path);
    case FileFormat::kCsv:
      return read_csv(path);
    case FileFormat::kUnknown:
      break;
  }
  const std::string ext = lower_extension(path);
  throw IoError(fmt::format(
      "{}: unknown recording format '{}'; accepted extensions: .hdf5, .h5 (BROAD layout), .csv",
      path, ext));
}

}  // namespace mimu::io
