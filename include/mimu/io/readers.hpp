// Readers for recordings: BROAD-layout HDF5 (libhdf5) and CSV.
#pragma once

#include <string>
#include <vector>

#include "mimu/io/recording.hpp"

namespace mimu::io {

/// Reads a BROAD-layout HDF5 file: datasets imu_gyr, imu_acc, imu_mag (N x 3),
/// optional opt_quat (N x 4), movement (N, bool or integer), optional time
/// (N, int64 ns, or float64 seconds as `time_s`) and attribute sampling_rate.
/// Throws IoError naming the file and dataset for a missing dataset, a wrong
/// shape or type, mismatched lengths, or a truncated/unreadable file.
///
/// Also reads a hub recording (docs/formats.md, "Hub recording"): one node,
/// selected as "file.hdf5#<node name>" or "file.hdf5#<index>" (default: the
/// first node); such files are opened in SWMR-read mode when still being
/// written or after their writer was killed.
Recording read_broad_hdf5(const std::string& path);

/// True when `path` (an optional "#node" suffix is ignored) is a hub recording.
bool is_hub_recording(const std::string& path);

/// The node groups of a hub recording, in chain order. Throws IoError for
/// another file.
std::vector<std::string> hub_recording_nodes(const std::string& path);

/// Reads a CSV recording; see docs/formats.md for the columns. Throws IoError
/// naming the file, line and column.
Recording read_csv(const std::string& path);

/// Dispatches on the extension (.hdf5/.h5 or .csv); a "#node" suffix after
/// the extension selects a hub recording's node.
Recording read_recording(const std::string& path);

}  // namespace mimu::io
