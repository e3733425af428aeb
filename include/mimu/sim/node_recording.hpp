// A simulated node's output as a recording: in memory (the layout every
// evaluation tool takes) and on disk in the BROAD HDF5 layout plus the
// simulator's truth (docs/formats.md), so that every tool that reads BROAD
// trials reads simulated sessions unchanged.
#pragma once

#include <string>

#include "mimu/io/recording.hpp"
#include "mimu/sim/simulator.hpp"

namespace mimu::sim {

/// A simulated node's readings as a Recording (raw readings, opt_quat = true
/// orientation), as io::read_broad_hdf5 would return them.
io::Recording to_recording(const NodeOutput& out);

/// A simulated node in the BROAD layout plus its truth: datasets truth_gyr,
/// truth_acc, truth_mag, truth_pos, truth_gyr_bias (N x 3), calib_{gyr,acc,
/// mag}_S (3 x 3) and calib_*_b (3); attributes scenario, node,
/// sensor_model, seed, mag_rate, calibration_json.
void write_simulated_hdf5(const std::string& path, const NodeOutput& out);

}  // namespace mimu::sim
