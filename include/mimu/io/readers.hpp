// Readers for recordings: BROAD-layout HDF5 (libhdf5) and CSV.
#pragma once

#include <string>

#include "mimu/io/recording.hpp"

namespace mimu::io {

/// Reads a BROAD-layout HDF5 file: datasets imu_gyr, imu_acc, imu_mag (N x 3),
/// optional opt_quat (N x 4), movement (N, bool or integer), optional time
/// (N, int64 ns, or float64 seconds as `time_s`) and attribute sampling_rate.
/// Throws IoError naming the file and dataset for a missing dataset, a wrong
/// shape or type, mismatched lengths, or a truncated/unreadable file.
Recording read_broad_hdf5(const std::string& path);

/// Reads a CSV recording; see docs/formats.md for the columns. Throws IoError
/// naming the file, line and column.
Recording read_csv(const std::string& path);

/// Dispatches on the extension (.hdf5/.h5 or .csv).
Recording read_recording(const std::string& path);

}  // namespace mimu::io
