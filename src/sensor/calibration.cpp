#include "mimu/sensor/calibration.hpp"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace mimu::sensor {

AxisCalibration::AxisCalibration(const Eigen::Matrix3d& scale_misalignment,
                                 const Eigen::Vector3d& bias)
    : s_(scale_misalignment), b_(bias) {
  if (!s_.allFinite() || !b_.allFinite())
    throw std::invalid_argument("calibration: S and b must be finite");
  const double det = s_.determinant();
  if (std::abs(det) < 1e-9)
    throw std::invalid_argument(fmt::format("calibration: S is singular (det = {:g})", det));
  s_inv_ = s_.inverse();
}

bool AxisCalibration::is_identity() const {
  return s_.isIdentity(0.0) && b_.isZero(0.0);
}

namespace {

using nlohmann::json;

Eigen::Matrix3d matrix_field(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3)
    throw std::runtime_error(where + ": expected a 3x3 array of numbers");
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    const json& row = j[static_cast<size_t>(r)];
    if (!row.is_array() || row.size() != 3)
      throw std::runtime_error(fmt::format("{}[{}]: expected 3 numbers", where, r));
    for (int c = 0; c < 3; ++c) {
      const json& v = row[static_cast<size_t>(c)];
      if (!v.is_number())
        throw std::runtime_error(fmt::format("{}[{}][{}]: expected a number", where, r, c));
      m(r, c) = v.get<double>();
    }
  }
  return m;
}

Eigen::Vector3d vector_field(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3)
    throw std::runtime_error(where + ": expected an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const json& e = j[static_cast<size_t>(i)];
    if (!e.is_number())
      throw std::runtime_error(fmt::format("{}[{}]: expected a number", where, i));
    v[i] = e.get<double>();
  }
  return v;
}

AxisCalibration axis_from_json(const json& root, const char* key, const std::string& file) {
  if (!root.contains(key)) return {};
  const json& j = root.at(key);
  const std::string where = fmt::format("{}: field '{}'", file, key);
  if (!j.is_object()) throw std::runtime_error(where + ": expected an object with S and b");
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  if (j.contains("S")) s = matrix_field(j.at("S"), where + ".S");
  if (j.contains("b")) b = vector_field(j.at("b"), where + ".b");
  try {
    return AxisCalibration(s, b);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(where + ": " + e.what());
  }
}

json axis_to_json(const AxisCalibration& a) {
  json s = json::array();
  for (int r = 0; r < 3; ++r)
    s.push_back(
        {a.scale_misalignment()(r, 0), a.scale_misalignment()(r, 1), a.scale_misalignment()(r, 2)});
  return {{"S", s}, {"b", {a.bias()[0], a.bias()[1], a.bias()[2]}}};
}

}  // namespace

NodeCalibration read_calibration_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open calibration file", path));
  json root;
  try {
    root = json::parse(in);
  } catch (const json::parse_error& e) {
    throw std::runtime_error(fmt::format("{}: not valid JSON ({})", path, e.what()));
  }
  if (!root.is_object()) throw std::runtime_error(path + ": expected a JSON object");
  NodeCalibration cal;
  try {
    if (root.contains("node_id")) cal.node_id = root.at("node_id").get<std::uint32_t>();
    if (root.contains("sensor_model"))
      cal.sensor_model = root.at("sensor_model").get<std::string>();
    if (root.contains("date")) cal.date = root.at("date").get<std::string>();
    if (root.contains("temperature_c") && !root.at("temperature_c").is_null()) {
      cal.temperature_c = root.at("temperature_c").get<double>();
      cal.has_temperature = true;
    }
  } catch (const json::exception& e) {
    throw std::runtime_error(fmt::format("{}: {}", path, e.what()));
  }
  cal.gyr = axis_from_json(root, "gyr", path);
  cal.acc = axis_from_json(root, "acc", path);
  cal.mag = axis_from_json(root, "mag", path);
  return cal;
}

void write_calibration_json(const std::string& path, const NodeCalibration& cal) {
  json root = {{"node_id", cal.node_id},
               {"sensor_model", cal.sensor_model},
               {"date", cal.date},
               {"gyr", axis_to_json(cal.gyr)},
               {"acc", axis_to_json(cal.acc)},
               {"mag", axis_to_json(cal.mag)}};
  root["temperature_c"] = cal.has_temperature ? json(cal.temperature_c) : json(nullptr);
  std::ofstream out(path);
  if (!out) throw std::runtime_error(fmt::format("{}: cannot write calibration file", path));
  out << root.dump(2) << "\n";
  if (!out) throw std::runtime_error(fmt::format("{}: write failed", path));
}

}  // namespace mimu::sensor
