// Writer for recordings in the BROAD HDF5 layout (docs/formats.md), the
// layout read_broad_hdf5 takes: what the simulator writes, so that every tool
// that reads BROAD trials reads simulated sessions unchanged.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "mimu/io/recording.hpp"
#include "mimu/sim/simulator.hpp"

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

/// A simulated node's readings as a Recording (raw readings, opt_quat = true
/// orientation), as read_broad_hdf5 would return them.
Recording to_recording(const sim::NodeOutput& out);

/// The calibration of a simulated node as the calibration JSON document
/// (sensor::read_calibration_json's layout).
std::string calibration_json(const sensor::NodeCalibration& cal);

/// A simulated node in the BROAD layout plus its truth: datasets truth_gyr,
/// truth_acc, truth_mag, truth_pos, truth_gyr_bias (N x 3), calib_{gyr,acc,
/// mag}_S (3 x 3) and calib_*_b (3); attributes scenario, node,
/// sensor_model, seed, mag_rate, calibration_json.
void write_simulated_hdf5(const std::string& path, const sim::NodeOutput& out);

}  // namespace mimu::io
