// Calibration records (Eq. 4-6 apply, JSON / EEPROM storage), their
// estimation (accelerometer, gyroscope, magnetometer; paper section 4.2),
// static-interval detection and the Allan deviation.
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "mimu/calib/allan.hpp"
#include "mimu/calib/inertial_calibration.hpp"
#include "mimu/calib/magnetometer_calibration.hpp"
#include "mimu/calib/static_detector.hpp"
#include "mimu/sensor/calibration.hpp"
#include "mimu/sensor/calibration_image.hpp"
#include "numpy_util.hpp"

namespace mimu::py {

namespace {

using sensor::AxisCalibration;
using sensor::NodeCalibration;

DoubleArray apply_rows(const AxisCalibration& c, const DoubleArray& raw) {
  auto rows = rows_from<3>(raw, "raw");
  for (auto& r : rows) r = c.apply(r);  // NaN rows stay NaN
  return array_from<3>(rows);
}

pyb::list intervals(const std::vector<calib::Interval>& iv) {
  pyb::list out;
  for (const auto& i : iv) out.append(pyb::make_tuple(i.begin, i.end));
  return out;
}

calib::StaticOptions static_options(double initial_rest_s, double threshold_factor) {
  calib::StaticOptions s;
  s.initial_rest_s = initial_rest_s;
  s.threshold_factor = threshold_factor;
  return s;
}

pyb::dict accel_result(const calib::AccelCalResult& r) {
  pyb::dict d;
  d["calibration"] = r.calibration;
  d["poses"] = intervals(r.poses);
  d["rms_before"] = r.rms_before;
  d["rms_after"] = r.rms_after;
  d["bias_sigma"] = array_from(r.bias_sigma);
  d["scale_sigma"] = array_from(r.scale_sigma);
  d["iterations"] = r.iterations;
  d["warnings"] = r.warnings;
  return d;
}

pyb::dict gyro_result(const calib::GyroCalResult& r) {
  pyb::dict d;
  d["calibration"] = r.calibration;
  d["bias_sigma"] = array_from(r.bias_sigma);
  d["rms_before"] = r.rms_before;
  d["rms_after"] = r.rms_after;
  d["iterations"] = r.iterations;
  d["warnings"] = r.warnings;
  return d;
}

pyb::dict mag_result(const calib::MagCalResult& r) {
  pyb::dict d;
  d["calibration"] = r.calibration;
  d["alignment"] = array_from(r.alignment);
  d["alignment_angle_deg"] = r.alignment_angle_deg;
  d["field_ut"] = r.field_ut;
  d["dip_deg"] = r.dip_deg;
  d["norm_std_before_ut"] = r.before.std;
  d["norm_std_after_ut"] = r.after.std;
  d["dip_std_before_deg"] = r.dip_std_before_deg;
  d["dip_std_after_deg"] = r.dip_std_after_deg;
  d["samples"] = r.samples;
  d["poses"] = r.poses;
  d["warnings"] = r.warnings;
  return d;
}

}  // namespace

void bind_calibration(pyb::module_& m) {
  pyb::class_<AxisCalibration>(m, "AxisCalibration", R"doc(
S and b of one three-axis sensor (raw = S true + b, Eq. 1-3); apply() gives
the calibrated reading S^-1 (raw - b) (Eq. 4-6).

AxisCalibration(scale_misalignment=identity (3, 3), bias=zeros (3,)); raises
ValueError when S is not finite or not invertible.
)doc")
      .def(pyb::init([](const pyb::object& s, const pyb::object& b) {
             const Eigen::Matrix3d sm = s.is_none()
                                            ? Eigen::Matrix3d::Identity()
                                            : mat3_from(DoubleArray(s), "scale_misalignment");
             const Eigen::Vector3d bv =
                 b.is_none() ? Eigen::Vector3d::Zero() : vec3_from(DoubleArray(b), "bias");
             return AxisCalibration(sm, bv);
           }),
           pyb::arg("scale_misalignment") = pyb::none(), pyb::arg("bias") = pyb::none())
      .def_property_readonly(
          "scale_misalignment",
          [](const AxisCalibration& c) { return array_from(c.scale_misalignment()); },
          "S (3, 3): scale, misalignment, soft iron.")
      .def_property_readonly(
          "bias", [](const AxisCalibration& c) { return array_from(c.bias()); },
          "b (3,): bias, hard iron.")
      .def("is_identity", &AxisCalibration::is_identity)
      .def("apply", &apply_rows, pyb::arg("raw"),
           "Calibrated readings S^-1 (raw - b) of (N, 3) raw readings.")
      .def("__repr__", [](const AxisCalibration& c) {
        return std::string("<mimu.AxisCalibration") + (c.is_identity() ? " identity>" : ">");
      });

  pyb::class_<NodeCalibration>(m, "NodeCalibration",
                               "What a node stores about itself: gyr, acc, mag AxisCalibration "
                               "records and node_id, sensor_model, date, temperature_c.")
      .def(pyb::init([](const AxisCalibration& gyr, const AxisCalibration& acc,
                        const AxisCalibration& mag, std::uint32_t node_id,
                        const std::string& sensor_model, const std::string& date,
                        std::optional<double> temperature_c) {
             NodeCalibration c;
             c.gyr = gyr;
             c.acc = acc;
             c.mag = mag;
             c.node_id = node_id;
             c.sensor_model = sensor_model;
             c.date = date;
             c.has_temperature = temperature_c.has_value();
             c.temperature_c = temperature_c.value_or(0.0);
             return c;
           }),
           pyb::arg("gyr") = AxisCalibration(), pyb::arg("acc") = AxisCalibration(),
           pyb::arg("mag") = AxisCalibration(), pyb::arg("node_id") = 0,
           pyb::arg("sensor_model") = "", pyb::arg("date") = "",
           pyb::arg("temperature_c") = pyb::none())
      .def_readwrite("gyr", &NodeCalibration::gyr)
      .def_readwrite("acc", &NodeCalibration::acc)
      .def_readwrite("mag", &NodeCalibration::mag)
      .def_readwrite("node_id", &NodeCalibration::node_id)
      .def_readwrite("sensor_model", &NodeCalibration::sensor_model)
      .def_readwrite("date", &NodeCalibration::date)
      .def_property_readonly(
          "temperature_c",
          [](const NodeCalibration& c) -> std::optional<double> {
            if (!c.has_temperature) return std::nullopt;
            return c.temperature_c;
          },
          "Temperature of the calibration in deg C, or None.")
      .def(
          "apply",
          [](const NodeCalibration& c, const DoubleArray& gyr, const DoubleArray& acc,
             const pyb::object& mag) {
            pyb::object m_out = pyb::none();
            if (!mag.is_none()) m_out = apply_rows(c.mag, DoubleArray(mag));
            return pyb::make_tuple(apply_rows(c.gyr, gyr), apply_rows(c.acc, acc), m_out);
          },
          pyb::arg("gyr"), pyb::arg("acc"), pyb::arg("mag") = pyb::none(),
          "Eq. 4-6 on (N, 3) raw readings: returns (gyr, acc, mag) calibrated (mag None when "
          "not given).");

  m.def("read_calibration", &sensor::read_calibration_file, pyb::arg("path"),
        "Reads a node calibration: JSON (docs/calibration.md) or EEPROM image (.bin).");
  m.def("write_calibration_json", &sensor::write_calibration_json, pyb::arg("path"),
        pyb::arg("calibration"), "Writes a node calibration as JSON.");

  m.def(
      "detect_static",
      [](const DoubleArray& acc, const pyb::object& gyr, double rate_hz, double initial_rest_s,
         double threshold_factor) {
        const auto a = rows_from<3>(acc, "acc");
        std::vector<Eigen::Vector3d> g;
        if (!gyr.is_none())
          g = rows_from<3>(DoubleArray(gyr), "gyr", static_cast<pyb::ssize_t>(a.size()));
        return intervals(
            calib::detect_static(a, g, rate_hz, static_options(initial_rest_s, threshold_factor))
                .intervals);
      },
      pyb::arg("acc"), pyb::arg("gyr"), pyb::arg("rate_hz"), pyb::kw_only(),
      pyb::arg("initial_rest_s") = 3.0, pyb::arg("threshold_factor") = 4.0,
      "Static intervals [(begin, end), ...] (samples, end exclusive) of a multi-pose session "
      "that starts with an initial rest (Tedaldi et al. 2014).");

  m.def(
      "calibrate_accelerometer",
      [](const DoubleArray& acc, const DoubleArray& gyr, double rate_hz, double gravity,
         double initial_rest_s, double threshold_factor) {
        const auto a = rows_from<3>(acc, "acc");
        const auto g = rows_from<3>(gyr, "gyr", static_cast<pyb::ssize_t>(a.size()));
        calib::AccelCalOptions o;
        o.gravity = gravity;
        o.detection = static_options(initial_rest_s, threshold_factor);
        return accel_result(calib::calibrate_accelerometer(a, g, rate_hz, o));
      },
      pyb::arg("acc"), pyb::arg("gyr"), pyb::arg("rate_hz"), pyb::kw_only(),
      pyb::arg("gravity") = 9.81, pyb::arg("initial_rest_s") = 3.0,
      pyb::arg("threshold_factor") = 4.0,
      "Multi-position accelerometer calibration from raw (N, 3) readings: a dict with "
      "'calibration' (AxisCalibration, S lower triangular), 'poses', 'rms_before', "
      "'rms_after' (m/s^2), 'bias_sigma', 'scale_sigma', 'iterations', 'warnings'.");

  m.def(
      "calibrate_gyroscope",
      [](const DoubleArray& gyr, const DoubleArray& acc, double rate_hz,
         const AxisCalibration& acc_cal, double initial_rest_s, double threshold_factor) {
        const auto g = rows_from<3>(gyr, "gyr");
        const auto a = rows_from<3>(acc, "acc", static_cast<pyb::ssize_t>(g.size()));
        const auto statics =
            calib::detect_static(a, g, rate_hz, static_options(initial_rest_s, threshold_factor));
        return gyro_result(
            calib::calibrate_gyroscope_poses(g, a, rate_hz, acc_cal, statics.intervals));
      },
      pyb::arg("gyr"), pyb::arg("acc"), pyb::arg("rate_hz"), pyb::arg("acc_calibration"),
      pyb::kw_only(), pyb::arg("initial_rest_s") = 3.0, pyb::arg("threshold_factor") = 4.0,
      "Gyroscope calibration without a turn-table (Tedaldi et al. 2014) from the same "
      "multi-pose session: bias from the initial rest, S so that the integrated gyro turns "
      "gravity from pose to pose. Returns a dict like calibrate_accelerometer's.");

  m.def(
      "calibrate_magnetometer",
      [](const DoubleArray& mag, const DoubleArray& acc, const DoubleArray& gyr, double rate_hz,
         const AxisCalibration& acc_cal, double field_ut, double initial_rest_s,
         double threshold_factor) {
        const auto mg = rows_from<3>(mag, "mag");
        const auto n = static_cast<pyb::ssize_t>(mg.size());
        calib::MagCalOptions o;
        o.field_ut = field_ut;
        o.detection = static_options(initial_rest_s, threshold_factor);
        return mag_result(calib::calibrate_magnetometer(
            mg, rows_from<3>(acc, "acc", n), rows_from<3>(gyr, "gyr", n), rate_hz, acc_cal, o));
      },
      pyb::arg("mag"), pyb::arg("acc"), pyb::arg("gyr"), pyb::arg("rate_hz"),
      pyb::arg("acc_calibration") = AxisCalibration(), pyb::kw_only(), pyb::arg("field_ut") = 0.0,
      pyb::arg("initial_rest_s") = 3.0, pyb::arg("threshold_factor") = 4.0,
      "In-field magnetometer calibration (ellipsoid fit, then alignment to the accelerometer "
      "axes by a constant dip): a dict with 'calibration', 'alignment', 'field_ut', 'dip_deg', "
      "norm and dip scatter before/after, 'warnings'.");

  m.def(
      "allan_deviation",
      [](const DoubleArray& y, double rate_hz, int points_per_decade, double max_tau_fraction) {
        check_shape(y, "y", 0);
        calib::AllanOptions o;
        o.points_per_decade = points_per_decade;
        o.max_tau_fraction = max_tau_fraction;
        const auto c = calib::allan_deviation(
            std::span<const double>(y.data(), static_cast<std::size_t>(y.shape(0))), rate_hz, o);
        const auto f = calib::fit_noise(c);
        pyb::dict d;
        d["tau_s"] = vector_array(c.tau_s);
        d["adev"] = vector_array(c.adev);
        d["noise_density"] = f.noise_density;
        d["bias_instability"] = f.bias_instability;
        d["random_walk"] = f.random_walk;
        d["min_adev"] = f.min_adev;
        d["min_tau_s"] = f.min_tau_s;
        return d;
      },
      pyb::arg("y"), pyb::arg("rate_hz"), pyb::kw_only(), pyb::arg("points_per_decade") = 10,
      pyb::arg("max_tau_fraction") = 0.1,
      "Overlapping Allan deviation of one axis y (N,) sampled at rate_hz: a dict with 'tau_s', "
      "'adev' and the fitted noise terms 'noise_density' (N), 'bias_instability' (B), "
      "'random_walk' (K), 'min_adev', 'min_tau_s'.");
}

}  // namespace mimu::py
