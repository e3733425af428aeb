// Writer for recordings in the BROAD HDF5 layout (docs/formats.md), the
// layout read_broad_hdf5 takes: what the simulator writes, so that every tool
// that reads BROAD trials reads simulated sessions unchanged.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include "mimu/io/recording.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::io {

/// Extra root-group objects written beside the BROAD datasets (the reader
/// ignores objects it does not know).
struct Hdf5Extras {
  struct Dataset {
    std::string name;
    std::size_t rows = 0, cols = 0;  // cols == 0: a 1-D dataset of `rows` values
    std::vector<double> data;        // row-major, rows * max(cols, 1) values
  };
  std::vector<Dataset> datasets;
  std::vector<std::pair<std::string, std::string>> string_attributes;
  std::vector<std::pair<std::string, double>> number_attributes;

  /// Appends an N x 3 dataset from vectors.
  void add_rows(const std::string& name, const std::vector<Eigen::Vector3d>& rows);
};

/// Writes imu_gyr, imu_acc, imu_mag (NaN rows: no sample), opt_quat (when
/// rec.ref_quat is not empty), movement (h5py-style bool enum, when not
/// empty), time_ns, and the attributes sampling_rate and info, then the
/// extras. Byte-reproducible: no object timestamps are stored, so the same
/// recording gives the same file. Throws IoError naming the file (and the
/// field) on mismatched lengths or a failed write; a failed write removes the
/// partial file.
void write_broad_hdf5(const std::string& path, const Recording& rec, const Hdf5Extras& extras = {});

/// A node calibration as the calibration JSON document
/// (sensor::read_calibration_json's layout).
std::string calibration_json(const sensor::NodeCalibration& cal);

}  // namespace mimu::io
