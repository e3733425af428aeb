// OpenSim OpenSense orientation files (.sto, quaternion tables): what
// OpenSense's IMU placer and IMU inverse kinematics read as orientations
// (OpenSim::OrientationsReference, read through STOFileAdapter_<Quaternion>).
//
// The layout, as OpenSim 4.x writes it (DelimFileAdapter, version 3):
//
//     DataRate=100.000000
//     DataType=Quaternion
//     version=3
//     OpenSimVersion=4.5
//     endheader
//     time<TAB>pelvis_imu<TAB>femur_r_imu
//     0<TAB>1,0,0,0<TAB>0.7071067811865476,0,0,0.7071067811865476
//
// Cells are tab-separated; a quaternion cell is w,x,y,z (scalar first)
// joined by commas; numbers have 16 significant digits (OpenSim's
// digits10 + 1), the rate six decimals (std::to_string, as OpenSense's own
// readers write it). There is no nRows/nColumns line: that belongs to the
// older version-1 .mot/.sto storage files, not to quaternion tables.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "mimu/math/quaternion.hpp"

namespace mimu::io {

/// Orientations of several IMUs on one time base.
struct OrientationTable {
  double rate_hz = 0;
  std::vector<double> time_s;
  std::vector<std::string> names;                      // column names without the _imu suffix
  std::vector<std::vector<math::Quat<double>>> quats;  // [column][sample]
};

/// Writes `table` as an OpenSense orientation file. Throws IoError naming the
/// file for a non-positive rate, no column, a name that is empty or holds a
/// tab, comma or line break, or columns of a length other than time_s's; a
/// failed write removes the partial file.
void write_opensense_sto(const std::filesystem::path& path, const OrientationTable& table);

/// Reads an OpenSense orientation file. Strict: DataRate (> 0) and
/// DataType=Quaternion must be in the header, every header line before
/// `endheader` is key=value, the column line starts with `time` and every
/// other column name ends in `_imu`, every row has one time and one w,x,y,z
/// cell per column, times strictly increase. Errors are IoError messages
/// `file:line: ...`.
OrientationTable read_opensense_sto(const std::filesystem::path& path);

}  // namespace mimu::io
