// Writers for filter output.
#pragma once

#include <string>

#include "mimu/io/recording.hpp"

namespace mimu::io {

/// CSV: header `time_s,qw,qx,qy,qz,yaw_deg,pitch_deg,roll_deg,flags`.
void write_estimates_csv(const std::string& path, const Estimates& est);

/// HDF5: datasets time_ns (N, int64), quat (N x 4), euler_zxy_deg (N x 3),
/// flags (N, uint32); attributes filter and frame.
void write_estimates_hdf5(const std::string& path, const Estimates& est);

/// Dispatches on the extension (.csv, .hdf5/.h5).
void write_estimates(const std::string& path, const Estimates& est);

}  // namespace mimu::io
