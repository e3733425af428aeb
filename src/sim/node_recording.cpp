#include "mimu/sim/node_recording.hpp"

#include <fmt/format.h>

#include "mimu/io/recording_writer.hpp"

namespace mimu::sim {

io::Recording to_recording(const NodeOutput& out) {
  io::Recording r;
  r.info = out.info;
  r.sampling_rate_hz = out.rate_hz;
  r.time_ns = out.time_ns;
  r.gyr = out.gyr;
  r.acc = out.acc;
  r.mag = out.mag;
  r.ref_quat = out.quat;
  r.movement = out.movement;
  return r;
}

void write_simulated_hdf5(const std::string& path, const NodeOutput& out) {
  io::Hdf5Extras x;
  x.add_rows("truth_gyr", out.truth_gyr);
  x.add_rows("truth_acc", out.truth_acc);
  x.add_rows("truth_mag", out.truth_mag);
  x.add_rows("truth_pos", out.truth_pos);
  x.add_rows("truth_gyr_bias", out.truth_gyr_bias);
  auto add_cal = [&](const char* name, const sensor::AxisCalibration& a) {
    io::Hdf5Extras::Dataset s{fmt::format("calib_{}_S", name), 3, 3, {}};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s.data.push_back(a.scale_misalignment()(r, c));
    x.datasets.push_back(std::move(s));
    const Eigen::Vector3d& b = a.bias();
    x.datasets.push_back({fmt::format("calib_{}_b", name), 3, 0, {b[0], b[1], b[2]}});
  };
  add_cal("gyr", out.calibration.gyr);
  add_cal("acc", out.calibration.acc);
  add_cal("mag", out.calibration.mag);
  if (out.truth_mount) {
    const Eigen::Vector4d& m = *out.truth_mount;
    x.datasets.push_back({"truth_mount", 4, 0, {m[0], m[1], m[2], m[3]}});
  }
  x.string_attributes.emplace_back("scenario", out.scenario);
  x.string_attributes.emplace_back("node", out.name);
  x.string_attributes.emplace_back("sensor_model", out.sensor_model);
  x.string_attributes.emplace_back("calibration_json", io::calibration_json(out.calibration));
  x.number_attributes.emplace_back("seed", static_cast<double>(out.seed));
  x.number_attributes.emplace_back("mag_rate", out.mag_rate_hz);
  io::write_broad_hdf5(path, to_recording(out), x);
}

}  // namespace mimu::sim
