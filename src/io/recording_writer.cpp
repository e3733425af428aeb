#include "mimu/io/recording_writer.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <system_error>

#include "mimu/io/hdf5_util.hpp"

namespace mimu::io {
namespace {

class Writer {
 public:
  explicit Writer(const std::string& path) : path_(path) {}

  void create() {
    // Object modification times would make every file differ; the same
    // recording must give the same bytes (and the root group's header comes
    // from the file creation list).
    h5::Handle fcpl = h5::plist_handle(H5Pcreate(H5P_FILE_CREATE));
    dcpl_ = h5::plist_handle(H5Pcreate(H5P_DATASET_CREATE));
    if (!fcpl.valid() || !dcpl_.valid() || H5Pset_obj_track_times(fcpl.get(), false) < 0 ||
        H5Pset_obj_track_times(dcpl_.get(), false) < 0) {
      throw IoError(
          fmt::format("{}: cannot set up HDF5 property lists{}", path_, h5::error_suffix()));
    }
    file_ = h5::file_handle(H5Fcreate(path_.c_str(), H5F_ACC_TRUNC, fcpl.get(), H5P_DEFAULT));
    if (!file_.valid())
      throw IoError(fmt::format("{}: cannot create HDF5 file{}", path_, h5::error_suffix()));
  }

  void dataset(const std::string& name, hid_t file_type, hid_t mem_type, std::size_t rows,
               std::size_t cols, const void* data) {
    const hsize_t dims[2] = {rows, cols};
    h5::Handle space = h5::space_handle(H5Screate_simple(cols == 0 ? 1 : 2, dims, nullptr));
    h5::Handle dset;
    if (space.valid())
      dset = h5::dataset_handle(H5Dcreate2(file_.get(), name.c_str(), file_type, space.get(),
                                           H5P_DEFAULT, dcpl_.get(), H5P_DEFAULT));
    if (!dset.valid() || H5Dwrite(dset.get(), mem_type, h5::kAll, h5::kAll, H5P_DEFAULT, data) < 0)
      throw IoError(
          fmt::format("{}: dataset '{}': cannot write{}", path_, name, h5::error_suffix()));
  }

  void string_attribute(const std::string& name, const std::string& value) {
    h5::Handle type = h5::type_handle(H5Tcopy(H5T_C_S1));
    h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
    bool ok = type.valid() && space.valid() && H5Tset_size(type.get(), h5::kVariable) >= 0 &&
              H5Tset_cset(type.get(), H5T_CSET_UTF8) >= 0;
    if (ok) {
      h5::Handle attr = h5::attr_handle(
          H5Acreate2(file_.get(), name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
      const char* text = value.c_str();
      ok = attr.valid() && H5Awrite(attr.get(), type.get(), &text) >= 0;
    }
    if (!ok)
      throw IoError(
          fmt::format("{}: attribute '{}': cannot write{}", path_, name, h5::error_suffix()));
  }

  void number_attribute(const std::string& name, double value) {
    h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
    h5::Handle attr;
    if (space.valid())
      attr = h5::attr_handle(H5Acreate2(file_.get(), name.c_str(), H5T_IEEE_F64LE, space.get(),
                                        H5P_DEFAULT, H5P_DEFAULT));
    if (!attr.valid() || H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0)
      throw IoError(
          fmt::format("{}: attribute '{}': cannot write{}", path_, name, h5::error_suffix()));
  }

  // h5py's bool: an int8 enum FALSE = 0, TRUE = 1, as in the BROAD files.
  void bool_dataset(const std::string& name, const std::vector<std::uint8_t>& v) {
    h5::Handle type = h5::type_handle(H5Tenum_create(H5T_NATIVE_INT8));
    const std::int8_t f = 0, t = 1;
    if (!type.valid() || H5Tenum_insert(type.get(), "FALSE", &f) < 0 ||
        H5Tenum_insert(type.get(), "TRUE", &t) < 0)
      throw IoError(fmt::format("{}: dataset '{}': cannot make the bool type{}", path_, name,
                                h5::error_suffix()));
    std::vector<std::int8_t> buf(v.begin(), v.end());
    dataset(name, type.get(), type.get(), buf.size(), 0, buf.data());
  }

  void finish() {
    if (!file_.close())
      throw IoError(fmt::format("{}: cannot finish writing{}", path_, h5::error_suffix()));
  }

 private:
  std::string path_;
  h5::Handle dcpl_;
  h5::Handle file_;  // after dcpl_: closed first
};

void check_lengths(const std::string& path, const Recording& rec, const Hdf5Extras& extras) {
  const std::size_t n = rec.gyr.size();
  if (n == 0) throw IoError(fmt::format("{}: nothing to write: 'imu_gyr' has no rows", path));
  auto check = [&](std::size_t m, const char* name) {
    if (m != n)
      throw IoError(
          fmt::format("{}: field '{}' has {} rows, but 'imu_gyr' has {}", path, name, m, n));
  };
  check(rec.acc.size(), "imu_acc");
  check(rec.mag.size(), "imu_mag");
  check(rec.time_ns.size(), "time_ns");
  if (!rec.ref_quat.empty()) check(rec.ref_quat.size(), "opt_quat");
  if (!rec.movement.empty()) check(rec.movement.size(), "movement");
  if (!(rec.sampling_rate_hz > 0))
    throw IoError(
        fmt::format("{}: field 'sampling_rate' must be > 0, found {}", path, rec.sampling_rate_hz));
  for (const auto& d : extras.datasets) {
    if (d.data.size() != d.rows * std::max<std::size_t>(d.cols, 1) || d.rows == 0)
      throw IoError(fmt::format("{}: dataset '{}': {} values do not fill {} x {}", path, d.name,
                                d.data.size(), d.rows, d.cols));
  }
}

}  // namespace

void Hdf5Extras::add_rows(const std::string& name, const std::vector<Eigen::Vector3d>& rows) {
  Dataset d;
  d.name = name;
  d.rows = rows.size();
  d.cols = 3;
  d.data.reserve(rows.size() * 3);
  for (const auto& r : rows) d.data.insert(d.data.end(), {r[0], r[1], r[2]});
  datasets.push_back(std::move(d));
}

void write_broad_hdf5(const std::string& path, const Recording& rec, const Hdf5Extras& extras) {
  check_lengths(path, rec, extras);
  const h5::Session session;
  RemoveOnFailure guard(path);
  Writer w(path);
  w.create();
  guard.arm();
  const std::size_t n = rec.size();
  // std::vector<Eigen::Vector?d> is a packed row-major N x ? array of doubles.
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double));
  static_assert(sizeof(Eigen::Vector4d) == 4 * sizeof(double));
  w.dataset("imu_gyr", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 3, rec.gyr.data());
  w.dataset("imu_acc", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 3, rec.acc.data());
  w.dataset("imu_mag", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 3, rec.mag.data());
  if (!rec.ref_quat.empty())
    w.dataset("opt_quat", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, n, 4, rec.ref_quat.data());
  if (!rec.movement.empty()) w.bool_dataset("movement", rec.movement);
  w.dataset("time_ns", H5T_STD_I64LE, H5T_NATIVE_INT64, n, 0, rec.time_ns.data());
  w.number_attribute("sampling_rate", rec.sampling_rate_hz);
  w.string_attribute("info", rec.info);
  for (const auto& d : extras.datasets)
    w.dataset(d.name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d.rows, d.cols, d.data.data());
  for (const auto& [name, value] : extras.string_attributes) w.string_attribute(name, value);
  for (const auto& [name, value] : extras.number_attributes) w.number_attribute(name, value);
  w.finish();
  guard.commit();
}

std::string calibration_json(const sensor::NodeCalibration& c) {
  auto axis = [](const sensor::AxisCalibration& a) {
    nlohmann::json s = nlohmann::json::array();
    for (int r = 0; r < 3; ++r)
      s.push_back({a.scale_misalignment()(r, 0), a.scale_misalignment()(r, 1),
                   a.scale_misalignment()(r, 2)});
    return nlohmann::json{{"S", s}, {"b", {a.bias()[0], a.bias()[1], a.bias()[2]}}};
  };
  nlohmann::json j = {{"node_id", c.node_id}, {"sensor_model", c.sensor_model},
                      {"date", c.date},       {"gyr", axis(c.gyr)},
                      {"acc", axis(c.acc)},   {"mag", axis(c.mag)}};
  j["temperature_c"] =
      c.has_temperature ? nlohmann::json(c.temperature_c) : nlohmann::json(nullptr);
  return j.dump(2) + "\n";
}

}  // namespace mimu::io
