#include "mimu/body/recording_store.hpp"

#include <fmt/format.h>

#include "mimu/io/hdf5_util.hpp"
#include "mimu/io/recording.hpp"

namespace mimu::body {
namespace {

namespace h5 = io::h5;

h5::Handle open_file(const std::string& path, unsigned flags) {
  h5::Handle f = h5::file_handle(H5Fopen(path.c_str(), flags, H5P_DEFAULT));
  if (!f.valid())
    throw io::IoError(fmt::format("{}: cannot open the HDF5 file{}", path, h5::error_suffix()));
  return f;
}

bool has_object(hid_t file, const char* name, bool attribute) {
  return attribute ? H5Aexists(file, name) > 0 : H5Lexists(file, name, H5P_DEFAULT) > 0;
}

}  // namespace

void store_calibration(const std::string& hdf5_path, const BodyCalibration& cal) {
  const h5::Session session;
  h5::Handle f = open_file(hdf5_path, H5F_ACC_RDWR);
  if (has_object(f.get(), kCalibrationAttribute, true) &&
      H5Adelete(f.get(), kCalibrationAttribute) < 0)
    throw io::IoError(fmt::format("{}: attribute '{}': cannot replace{}", hdf5_path,
                                  kCalibrationAttribute, h5::error_suffix()));
  h5::Handle type = h5::type_handle(H5Tcopy(H5T_C_S1));
  h5::Handle space = h5::space_handle(H5Screate(H5S_SCALAR));
  bool ok = type.valid() && space.valid() && H5Tset_size(type.get(), h5::kVariable) >= 0 &&
            H5Tset_cset(type.get(), H5T_CSET_UTF8) >= 0;
  const std::string text = to_json(cal).dump();
  if (ok) {
    h5::Handle attr = h5::attr_handle(H5Acreate2(f.get(), kCalibrationAttribute, type.get(),
                                                 space.get(), H5P_DEFAULT, H5P_DEFAULT));
    const char* p = text.c_str();
    ok = attr.valid() && H5Awrite(attr.get(), type.get(), &p) >= 0;
  }
  if (!ok || !f.close())
    throw io::IoError(fmt::format("{}: attribute '{}': cannot write{}", hdf5_path,
                                  kCalibrationAttribute, h5::error_suffix()));
}

std::optional<BodyCalibration> load_calibration(const std::string& hdf5_path,
                                                const BodyModel* model) {
  std::string text;
  {
    const h5::Session session;
    h5::Handle f = open_file(hdf5_path, H5F_ACC_RDONLY);
    if (!has_object(f.get(), kCalibrationAttribute, true)) return std::nullopt;
    h5::Handle attr = h5::attr_handle(H5Aopen(f.get(), kCalibrationAttribute, H5P_DEFAULT));
    h5::Handle ftype = h5::type_handle(attr.valid() ? H5Aget_type(attr.get()) : -1);
    if (!ftype.valid() || H5Tis_variable_str(ftype.get()) <= 0)
      throw io::IoError(fmt::format("{}: attribute '{}': expected a variable-length string",
                                    hdf5_path, kCalibrationAttribute));
    h5::Handle mtype = h5::type_handle(H5Tcopy(H5T_C_S1));
    H5Tset_size(mtype.get(), h5::kVariable);
    H5Tset_cset(mtype.get(), H5T_CSET_UTF8);
    char* p = nullptr;
    if (H5Aread(attr.get(), mtype.get(), &p) < 0)
      throw io::IoError(fmt::format("{}: attribute '{}': cannot read{}", hdf5_path,
                                    kCalibrationAttribute, h5::error_suffix()));
    text = p != nullptr ? p : "";
    H5free_memory(p);
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw BodyError(fmt::format("{}: attribute '{}': not valid JSON ({})", hdf5_path,
                                kCalibrationAttribute, e.what()));
  }
  return calibration_from_json(j, hdf5_path + ":" + kCalibrationAttribute, model);
}

std::optional<Quatd> read_truth_mount(const std::string& hdf5_path) {
  const h5::Session session;
  h5::Handle f = open_file(hdf5_path, H5F_ACC_RDONLY);
  if (!has_object(f.get(), "truth_mount", false)) return std::nullopt;
  h5::Handle d = h5::dataset_handle(H5Dopen2(f.get(), "truth_mount", H5P_DEFAULT));
  h5::Handle space = h5::space_handle(d.valid() ? H5Dget_space(d.get()) : -1);
  if (!space.valid() || H5Sget_simple_extent_npoints(space.get()) != 4)
    throw io::IoError(fmt::format("{}: dataset 'truth_mount': expected 4 values", hdf5_path));
  Quatd q;
  if (H5Dread(d.get(), H5T_NATIVE_DOUBLE, h5::kAll, h5::kAll, H5P_DEFAULT, q.data()) < 0)
    throw io::IoError(
        fmt::format("{}: dataset 'truth_mount': cannot read{}", hdf5_path, h5::error_suffix()));
  return q;
}

}  // namespace mimu::body
