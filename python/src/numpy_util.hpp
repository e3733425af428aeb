// numpy <-> Eigen row conversions shared by the binding files: N x 3 and
// N x 4 float64 arrays in, the same shapes out, with errors that name the
// argument and the shape found.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace mimu::py {

namespace pyb = pybind11;
using DoubleArray = pyb::array_t<double, pyb::array::c_style | pyb::array::forcecast>;

/// Raises ValueError unless `a` is N x cols (or, for cols == 0, 1-D).
inline void check_shape(const DoubleArray& a, const char* name, pyb::ssize_t cols,
                        pyb::ssize_t rows = -1) {
  const bool ok = cols == 0 ? a.ndim() == 1 : (a.ndim() == 2 && a.shape(1) == cols);
  if (!ok) {
    std::string shape = "(";
    for (pyb::ssize_t i = 0; i < a.ndim(); ++i)
      shape += (i ? ", " : "") + std::to_string(a.shape(i));
    shape += a.ndim() == 1 ? ",)" : ")";
    throw pyb::value_error(std::string(name) + ": expected an array of shape " +
                           (cols == 0 ? "(N,)" : "(N, " + std::to_string(cols) + ")") + ", got " +
                           shape);
  }
  if (rows >= 0 && a.shape(0) != rows)
    throw pyb::value_error(std::string(name) + ": expected " + std::to_string(rows) +
                           " rows (as the other arrays), got " + std::to_string(a.shape(0)));
}

template <int Cols>
std::vector<Eigen::Matrix<double, Cols, 1>> rows_from(const DoubleArray& a, const char* name,
                                                      pyb::ssize_t rows = -1) {
  check_shape(a, name, Cols, rows);
  std::vector<Eigen::Matrix<double, Cols, 1>> out(static_cast<std::size_t>(a.shape(0)));
  const double* p = a.data();
  for (std::size_t i = 0; i < out.size(); ++i)
    for (int k = 0; k < Cols; ++k) out[i][k] = p[i * Cols + static_cast<std::size_t>(k)];
  return out;
}

template <int Cols>
DoubleArray array_from(const std::vector<Eigen::Matrix<double, Cols, 1>>& rows) {
  DoubleArray out({static_cast<pyb::ssize_t>(rows.size()), static_cast<pyb::ssize_t>(Cols)});
  double* p = out.mutable_data();
  for (std::size_t i = 0; i < rows.size(); ++i)
    for (int k = 0; k < Cols; ++k) p[i * Cols + static_cast<std::size_t>(k)] = rows[i][k];
  return out;
}

/// A read-only (N, Cols) view of rows held by `owner` (no copy): the array
/// keeps `owner` alive, and numpy refuses writes into it.
template <int Cols>
DoubleArray view_of(const std::vector<Eigen::Matrix<double, Cols, 1>>& rows, pyb::handle owner) {
  static_assert(sizeof(Eigen::Matrix<double, Cols, 1>) == Cols * sizeof(double));
  DoubleArray out(
      {static_cast<pyb::ssize_t>(rows.size()), static_cast<pyb::ssize_t>(Cols)},
      {static_cast<pyb::ssize_t>(Cols * sizeof(double)), static_cast<pyb::ssize_t>(sizeof(double))},
      rows.empty() ? nullptr : rows.front().data(), owner);
  pyb::detail::array_proxy(out.ptr())->flags &= ~pyb::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return out;
}

/// A read-only (N,) view of values held by `owner` (no copy).
template <typename T>
pyb::array_t<T> view_of(const std::vector<T>& v, pyb::handle owner) {
  pyb::array_t<T> out(static_cast<pyb::ssize_t>(v.size()), v.data(), owner);
  pyb::detail::array_proxy(out.ptr())->flags &= ~pyb::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return out;
}

template <typename T>
pyb::array_t<T> vector_array(const std::vector<T>& v) {
  pyb::array_t<T> out(static_cast<pyb::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

inline Eigen::Vector3d vec3_from(const DoubleArray& a, const char* name) {
  if (a.ndim() != 1 || a.shape(0) != 3)
    throw pyb::value_error(std::string(name) + ": expected 3 values");
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

inline Eigen::Matrix3d mat3_from(const DoubleArray& a, const char* name) {
  if (a.ndim() != 2 || a.shape(0) != 3 || a.shape(1) != 3)
    throw pyb::value_error(std::string(name) + ": expected a 3 x 3 array");
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a.data()[r * 3 + c];
  return m;
}

inline DoubleArray array_from(const Eigen::Vector3d& v) {
  DoubleArray out(3);
  for (int k = 0; k < 3; ++k) out.mutable_data()[k] = v[k];
  return out;
}

inline DoubleArray array_from(const Eigen::Matrix3d& m) {
  DoubleArray out({3, 3});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.mutable_data()[r * 3 + c] = m(r, c);
  return out;
}

/// Python object (dict, list, number, bool, str, None) <-> JSON, through the
/// json module: exact for every value JSON can hold.
inline nlohmann::json json_from(const pyb::handle& obj) {
  if (obj.is_none()) return nlohmann::json::object();
  const std::string text = pyb::str(pyb::module_::import("json").attr("dumps")(obj));
  return nlohmann::json::parse(text);
}

inline pyb::object object_from(const nlohmann::json& j) {
  return pyb::module_::import("json").attr("loads")(j.dump());
}

/// Timestamps: an integer array is nanoseconds, a float array seconds
/// (rounded to the nearest nanosecond).
std::vector<std::int64_t> times_ns_from(const pyb::array& t, const char* name);

}  // namespace mimu::py
