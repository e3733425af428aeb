// The offline chain (run_filter, as `mimu eval` runs it) and the error
// figures: BROAD's RMSE and the paper's Table 2 bands.
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "mimu/eval/benchmark.hpp"
#include "mimu/eval/metrics.hpp"
#include "mimu/eval/offline.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"
#include "numpy_util.hpp"

namespace mimu::py {

namespace {

io::Estimates run(const io::Recording& rec, const std::string& filter, const pyb::object& params,
                  std::optional<bool> static_gyro_bias, const pyb::object& gyro_bias_params,
                  bool single_precision, bool use_magnetometer,
                  std::optional<bool> repeated_mag_as_missing,
                  std::optional<sensor::NodeCalibration> calibration, bool offline,
                  const std::string& frame) {
  eval::RunOptions o;
  o.filter = filter;
  o.params = json_from(params);
  o.static_gyro_bias = static_gyro_bias;
  o.gyro_bias_params = json_from(gyro_bias_params);
  o.single_precision = single_precision;
  o.use_magnetometer = use_magnetometer;
  o.repeated_mag_as_missing = repeated_mag_as_missing;
  o.calibration = std::move(calibration);
  o.offline = offline;
  const auto f = math::parse_earth_frame(frame);
  if (!f) throw pyb::value_error("frame: expected enu, ned or nwu, got '" + frame + "'");
  io::Estimates est;
  {
    pyb::gil_scoped_release release;
    est = eval::run_filter(rec, o);
    eval::express_estimates(est, *f);
  }
  return est;
}

pyb::dict band_dict(const eval::Band& b) {
  pyb::dict d;
  d["yaw_deg"] = b.yaw_deg;
  d["pitch_deg"] = b.pitch_deg;
  d["roll_deg"] = b.roll_deg;
  d["samples"] = b.samples;
  return d;
}

}  // namespace

void bind_eval(pyb::module_& m) {
  m.def("run_filter", &run, pyb::arg("recording"), pyb::arg("filter") = "robust",
        pyb::arg("params") = pyb::none(), pyb::kw_only(),
        pyb::arg("static_gyro_bias") = pyb::none(), pyb::arg("gyro_bias_params") = pyb::none(),
        pyb::arg("single_precision") = false, pyb::arg("use_magnetometer") = true,
        pyb::arg("repeated_mag_as_missing") = pyb::none(), pyb::arg("calibration") = pyb::none(),
        pyb::arg("offline") = false, pyb::arg("frame") = "enu",
        R"doc(
Runs a filter over a recording as `mimu fuse` / `mimu eval` do: calibration
(a NodeCalibration, Eq. 4-6) -> in-field static gyro bias (default: on for
ekf1/ekf2, off for the baselines) -> filter. repeated_mag_as_missing: a
magnetometer row equal to the previous one is a held value (default: on for
the EKFs). offline=True blends a forward and a time-reversed pass (acausal).
Returns Estimates in `frame` (enu, ned, nwu) with ZXY Euler angles.
)doc");

  pyb::class_<eval::BroadErrors>(m, "BroadErrors",
                                 "BROAD's RMS error figures in degrees over the counted samples.")
      .def_readonly("total_rmse_deg", &eval::BroadErrors::total_rmse_deg)
      .def_readonly("heading_rmse_deg", &eval::BroadErrors::heading_rmse_deg)
      .def_readonly("inclination_rmse_deg", &eval::BroadErrors::inclination_rmse_deg)
      .def_readonly("samples", &eval::BroadErrors::samples, "Samples that counted.")
      .def("__repr__", [](const eval::BroadErrors& e) {
        return "<mimu.BroadErrors total " + std::to_string(e.total_rmse_deg) + " deg, heading " +
               std::to_string(e.heading_rmse_deg) + " deg, inclination " +
               std::to_string(e.inclination_rmse_deg) + " deg over " + std::to_string(e.samples) +
               " samples>";
      });

  m.def(
      "error_angles",
      [](const DoubleArray& q_est, const DoubleArray& q_ref) {
        const auto e = rows_from<4>(q_est, "q_est");
        const auto r = rows_from<4>(q_ref, "q_ref", static_cast<pyb::ssize_t>(e.size()));
        DoubleArray out({static_cast<pyb::ssize_t>(e.size()), pyb::ssize_t(3)});
        for (std::size_t i = 0; i < e.size(); ++i) {
          const auto a = eval::error_angles(e[i], r[i]);
          out.mutable_data()[3 * i] = a.total_deg;
          out.mutable_data()[3 * i + 1] = a.heading_deg;
          out.mutable_data()[3 * i + 2] = a.inclination_deg;
        }
        return out;
      },
      pyb::arg("q_est"), pyb::arg("q_ref"),
      "BROAD's per-sample error angles (N, 3): total, heading, inclination in degrees, from "
      "q_err = q_est (x) conj(q_ref). NaN reference rows give NaN.");

  m.def(
      "broad_errors",
      [](const DoubleArray& q_est, const DoubleArray& q_ref, const pyb::object& movement) {
        const auto e = rows_from<4>(q_est, "q_est");
        const auto r = rows_from<4>(q_ref, "q_ref", static_cast<pyb::ssize_t>(e.size()));
        std::vector<std::uint8_t> mv;
        if (!movement.is_none()) {
          const auto a = pyb::array_t<std::uint8_t, pyb::array::forcecast>(movement);
          mv.assign(a.data(), a.data() + a.size());
        }
        return eval::broad_errors(e, r, mv);
      },
      pyb::arg("q_est"), pyb::arg("q_ref"), pyb::arg("movement") = pyb::none(),
      "BROAD's RMSE figures (BroadErrors) over samples with movement != 0 (all when movement is "
      "None) and a finite reference. Raises ValueError when lengths differ or nothing counts.");

  m.def(
      "evaluate",
      [](const io::Recording& rec, const io::Estimates& est) {
        if (!rec.has_reference())
          throw pyb::value_error(rec.source + ": no reference orientation to evaluate against");
        return eval::broad_errors(est.quat, rec.ref_quat, rec.movement);
      },
      pyb::arg("recording"), pyb::arg("estimates"),
      "BROAD's RMSE figures of estimates (ENU) against the recording's reference over its "
      "movement samples: the per-trial figure of `mimu eval`.");

  m.def(
      "table2_bands",
      [](const DoubleArray& q_est, const DoubleArray& q_ref, const DoubleArray& gyr, double rate_hz,
         double rest_below_dps, double fast_above_dps, double smoothing_s, double coverage) {
        const auto e = rows_from<4>(q_est, "q_est");
        const auto n = static_cast<pyb::ssize_t>(e.size());
        eval::Table2Options o;
        o.rest_below_dps = rest_below_dps;
        o.fast_above_dps = fast_above_dps;
        o.smoothing_s = smoothing_s;
        o.coverage = coverage;
        const auto t = eval::table2_bands(e, rows_from<4>(q_ref, "q_ref", n),
                                          rows_from<3>(gyr, "gyr", n), rate_hz, o);
        pyb::dict d;
        d["rest"] = band_dict(t.rest);
        d["slow"] = band_dict(t.slow);
        d["fast"] = band_dict(t.fast);
        return d;
      },
      pyb::arg("q_est"), pyb::arg("q_ref"), pyb::arg("gyr"), pyb::arg("rate_hz"), pyb::kw_only(),
      pyb::arg("rest_below_dps") = 5.0, pyb::arg("fast_above_dps") = 60.0,
      pyb::arg("smoothing_s") = 0.25, pyb::arg("coverage") = 0.95,
      "The paper's Table 2: per movement class ('rest', 'slow', 'fast' by the smoothed gyro "
      "rate), the ZXY Euler error band (yaw_deg, pitch_deg, roll_deg) holding `coverage` of the "
      "samples, and the sample count.");

  m.def(
      "euler_zxy",
      [](const DoubleArray& quat) {
        const auto q = rows_from<4>(quat, "quat");
        std::vector<Eigen::Vector3d> out(q.size());
        for (std::size_t i = 0; i < q.size(); ++i) {
          const auto e = math::euler_zxy_from_quat<double>(q[i]);
          out[i] = Eigen::Vector3d(e.yaw * math::kDegPerRad, e.pitch * math::kDegPerRad,
                                   e.roll * math::kDegPerRad);
        }
        return array_from<3>(out);
      },
      pyb::arg("quat"), "ZXY Euler angles (N, 3) in degrees (yaw, pitch, roll) of (N, 4) quats.");

  m.def("trial_name", &eval::trial_name, pyb::arg("path"),
        "A trial's name: the file name without folder and extension.");
  m.def("broad_tuning_trials", &eval::broad_tuning_trials,
        "The BROAD trials the filters' defaults were tuned on.");
  m.def("broad_holdout_trials", &eval::broad_holdout_trials,
        "The BROAD trials held out of tuning.");
  m.def("read_trial_groups", &eval::read_trial_groups, pyb::arg("trials_json"),
        "BROAD's trial groups from trials.json: trial name -> group names.");
}

}  // namespace mimu::py
