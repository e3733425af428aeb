// The body calibration kept with the recording: a string attribute
// `body_calibration_json` on the root group of each node's HDF5 file (the
// BROAD reader ignores attributes it does not know), written in place.
#pragma once

#include <optional>
#include <string>

#include "mimu/body/calibration.hpp"

namespace mimu::body {

inline constexpr const char* kCalibrationAttribute = "body_calibration_json";

/// Adds (or replaces) the attribute in an existing HDF5 file; io::IoError
/// naming the file when it cannot be opened for writing.
void store_calibration(const std::string& hdf5_path, const BodyCalibration& cal);

/// The stored calibration, or nullopt when the file has none.
std::optional<BodyCalibration> load_calibration(const std::string& hdf5_path,
                                                const BodyModel* model = nullptr);

/// The simulator's truth_mount dataset (body -> sensor, [w, x, y, z]), or
/// nullopt when the file has none.
std::optional<Quatd> read_truth_mount(const std::string& hdf5_path);

}  // namespace mimu::body
