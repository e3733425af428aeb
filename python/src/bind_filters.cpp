// The orientation filters: any registry filter by name with its parameters
// as a dict, per-sample update and batch update over N x 3 arrays, and the
// filters' internal states.
#include <pybind11/stl.h>

#include <cmath>

#include "bindings.hpp"
#include "mimu/eval/node_front_end.hpp"
#include "mimu/fusion/registry.hpp"
#include "numpy_util.hpp"

namespace mimu::py {

std::vector<std::int64_t> times_ns_from(const pyb::array& t, const char* name) {
  if (t.ndim() != 1) throw pyb::value_error(std::string(name) + ": expected a 1-D array");
  std::vector<std::int64_t> out(static_cast<std::size_t>(t.shape(0)));
  if (pyb::dtype::of<std::int64_t>().kind() == t.dtype().kind()) {
    const auto ns = pyb::array_t<std::int64_t, pyb::array::c_style | pyb::array::forcecast>(t);
    std::copy(ns.data(), ns.data() + ns.size(), out.begin());
    return out;
  }
  const DoubleArray s(t);
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double v = s.data()[i];
    if (!std::isfinite(v))
      throw pyb::value_error(std::string(name) + ": time " + std::to_string(i) + " is not finite");
    out[i] = std::llround(v * 1e9);
  }
  return out;
}

namespace {

using fusion::OrientationFilter;

/// A filter's internal states (fusion::StateVisitor) as a dict: vectors and
/// matrices as NumPy arrays, flags as bool, labels as str.
class DictVisitor final : public fusion::StateVisitor<double> {
 public:
  explicit DictVisitor(pyb::dict& d) : d_(d) {}
  void scalar(const char* name, double value) override { d_[name] = value; }
  void vector(const char* name, const Eigen::Vector3d& value) override {
    d_[name] = array_from(value);
  }
  void flag(const char* name, bool value) override { d_[name] = value; }
  void matrix(const char* name, const double* data, int rows, int cols) override {
    DoubleArray m({pyb::ssize_t(rows), pyb::ssize_t(cols)});
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) m.mutable_data()[r * cols + c] = data[c * rows + r];
    d_[name] = m;
  }
  void label(const char* name, const char* value) override { d_[name] = value; }

 private:
  pyb::dict& d_;
};

class Filter {
 public:
  Filter(const std::string& name, const pyb::object& params, std::optional<bool> static_gyro_bias,
         std::optional<bool> repeated_mag_as_missing)
      : name_(name), params_(json_from(params)) {
    opt_.filter = name_;
    opt_.params = params_;
    opt_.static_gyro_bias = static_gyro_bias;
    opt_.repeated_mag_as_missing = repeated_mag_as_missing;
    make();
  }

  void reset() { make(); }

  DoubleArray update(const DoubleArray& gyr, const DoubleArray& acc, const pyb::object& mag,
                     const pyb::object& t, const pyb::object& t_ns) {
    if (t.is_none() == t_ns.is_none())
      throw pyb::value_error("update: give the sample time as exactly one of t (s) or t_ns (ns)");
    const std::int64_t t_ns_ =
        t.is_none() ? t_ns.cast<std::int64_t>() : std::llround(t.cast<double>() * 1e9);
    const Eigen::Vector3d m = mag.is_none() ? kNoMag : vec3_from(DoubleArray(mag), "mag");
    front_->update(t_ns_, vec3_from(gyr, "gyr"), vec3_from(acc, "acc"), m, !mag.is_none());
    return quaternion();
  }

  pyb::tuple update_batch(const pyb::array& t, const DoubleArray& gyr, const DoubleArray& acc,
                          const pyb::object& mag) {
    const auto g = rows_from<3>(gyr, "gyr");
    const auto n = static_cast<pyb::ssize_t>(g.size());
    const auto a = rows_from<3>(acc, "acc", n);
    std::vector<Eigen::Vector3d> m;
    if (!mag.is_none()) m = rows_from<3>(DoubleArray(mag), "mag", n);
    const auto times = times_ns_from(t, "t");
    if (static_cast<pyb::ssize_t>(times.size()) != n)
      throw pyb::value_error("t: expected " + std::to_string(n) + " values (as gyr), got " +
                             std::to_string(times.size()));
    DoubleArray quat({n, pyb::ssize_t(4)});
    pyb::array_t<std::uint32_t> flags(n);
    double* q = quat.mutable_data();
    std::uint32_t* f = flags.mutable_data();
    {
      pyb::gil_scoped_release release;  // the arrays are ours; others may run meanwhile
      for (std::size_t i = 0; i < g.size(); ++i) {
        front_->update(times[i], g[i], a[i], m.empty() ? kNoMag : m[i], !m.empty());
        const auto qi = front_->filter().quaternion();
        for (int k = 0; k < 4; ++k) q[i * 4 + static_cast<std::size_t>(k)] = qi[k];
        f[i] = front_->filter().flags();
      }
    }
    return pyb::make_tuple(quat, flags);
  }

  DoubleArray quaternion() const {
    const auto q = front_->filter().quaternion();
    DoubleArray out(4);
    for (int k = 0; k < 4; ++k) out.mutable_data()[k] = q[k];
    return out;
  }
  std::uint32_t flags() const { return front_->filter().flags(); }
  bool initialised() const { return front_->filter().initialised(); }
  const std::string& name() const { return name_; }

  /// The full parameter set in force: the defaults overlaid by what was given.
  pyb::object params() const {
    nlohmann::json full = fusion::default_params(name_);
    full.merge_patch(params_);
    return object_from(full);
  }

  pyb::dict state() const {
    pyb::dict d;
    d["quaternion"] = quaternion();
    d["flags"] = flags();
    d["initialised"] = initialised();
    DictVisitor v(d);
    front_->filter().visit_internal_states(v);
    return d;
  }

 private:
  void make() { front_ = std::make_unique<eval::NodeFrontEnd<double>>(opt_); }

  inline static const Eigen::Vector3d kNoMag = Eigen::Vector3d::Constant(std::nan(""));
  std::string name_;
  nlohmann::json params_;
  eval::NodeFrontEndOptions opt_;
  // The hub's and run_filter's per-node chain (eval/node_front_end.hpp) with
  // an identity calibration: the static gyro bias and held magnetometer rows
  // as the filter's defaults, or as chosen.
  std::unique_ptr<eval::NodeFrontEnd<double>> front_;
};

}  // namespace

void bind_filters(pyb::module_& m) {
  m.def("filter_names", &fusion::filter_names,
        "Names of the orientation filters, the default first (robust, ekf2, ekf1, madgwick, "
        "mahony).");
  m.def(
      "default_params",
      [](const std::string& name) { return object_from(fusion::default_params(name)); },
      pyb::arg("name"),
      "The full parameter set of filter `name` with its defaults, as a dict. Raises ParamError "
      "for an unknown name.");
  m.def(
      "describe_params",
      [](const std::string& name) { return object_from(fusion::describe_params(name)); },
      pyb::arg("name"),
      "The rows of a parameter table (a filter's name or 'gyro_bias'): name, type, default, "
      "bound, unit, doc; the table that reads and writes parameter files (docs/params.md).");
  m.def("uses_static_gyro_bias_by_default", &fusion::uses_static_gyro_bias_by_default,
        pyb::arg("name"),
        "Whether run_filter precedes this filter with the in-field static gyro bias by default "
        "(the paper's EKFs: yes; the baselines: no).");

  pyb::dict flag_bits;
  const std::pair<const char*, std::uint32_t> kFlags[] = {
      {"bad_time", fusion::kFlagBadTime},
      {"bad_gyr", fusion::kFlagBadGyr},
      {"bad_acc", fusion::kFlagBadAcc},
      {"bad_mag", fusion::kFlagBadMag},
      {"acc_used", fusion::kFlagAccUsed},
      {"mag_used", fusion::kFlagMagUsed},
      {"initialising", fusion::kFlagInitialising},
      {"mag_rejected", fusion::kFlagMagRejected},
      {"acc_rejected", fusion::kFlagAccRejected},
      {"rest", fusion::kFlagRest},
      {"mag_disturbed_norm", fusion::kFlagMagDisturbedNorm},
      {"mag_disturbed_dip", fusion::kFlagMagDisturbedDip},
      {"mag_disturbed_innovation", fusion::kFlagMagDisturbedInnovation}};
  for (const auto& [name, bit] : kFlags) flag_bits[name] = bit;
  m.attr("FLAGS") = flag_bits;

  pyb::class_<Filter>(m, "Filter", R"doc(
An orientation filter from the registry (robust, ekf2, ekf1, madgwick, mahony).

Filter(name="robust", params=None): params is a dict holding any subset of
default_params(name); an unknown or mistyped key raises ParamError naming it.
Quaternions are [w, x, y, z], the sensor frame relative to ENU. Inputs are
calibrated readings: gyr in rad/s, acc in m/s^2, mag in uT (a NaN row, or
mag=None, means no magnetometer sample at that step).

Filter(name, params, static_gyro_bias=None, repeated_mag_as_missing=None):
the per-node chain of the hub and of `mimu eval` runs in front of the filter,
so streaming gives what run_filter() gives: the in-field static gyro bias
(section 4.2; estimated causally from the rest at the start) and a
magnetometer row equal to the one before it taken as no sample. None picks
the filter's own default (uses_static_gyro_bias_by_default(name): on for the
paper's EKFs, which assume a bias-free gyro); False/True force it. The
inputs must be calibrated; run_filter() also applies a calibration file.
)doc")
      .def(pyb::init<const std::string&, const pyb::object&, std::optional<bool>,
                     std::optional<bool>>(),
           pyb::arg("name") = "robust", pyb::arg("params") = pyb::none(), pyb::kw_only(),
           pyb::arg("static_gyro_bias") = pyb::none(),
           pyb::arg("repeated_mag_as_missing") = pyb::none())
      .def("reset", &Filter::reset, "Forget the state; the next sample starts the filter again.")
      .def("update", &Filter::update, pyb::arg("gyr"), pyb::arg("acc"),
           pyb::arg("mag") = pyb::none(), pyb::kw_only(), pyb::arg("t") = pyb::none(),
           pyb::arg("t_ns") = pyb::none(),
           "One step with 3-vectors gyr, acc and optionally mag, at time t (s) or t_ns (int ns). "
           "Returns the quaternion [w, x, y, z] after the step.")
      .def("update_batch", &Filter::update_batch, pyb::arg("t"), pyb::arg("gyr"), pyb::arg("acc"),
           pyb::arg("mag") = pyb::none(),
           "Runs the filter over N samples: t is (N,) seconds (float) or nanoseconds (int64), "
           "gyr, acc, mag are (N, 3) float64 (mag may be None; NaN rows are no sample). Returns "
           "(quat (N, 4), flags (N,) uint32), exactly what N calls of update() give. The filter "
           "keeps its state, so batches can follow each other.")
      .def_property_readonly("quaternion", &Filter::quaternion,
                             "Orientation after the last update, [w, x, y, z].")
      .def_property_readonly("flags", &Filter::flags,
                             "FLAGS bits of the last update (see flag_names).")
      .def_property_readonly("initialised", &Filter::initialised,
                             "Whether the filter has a usable orientation yet.")
      .def_property_readonly("name", &Filter::name, "The filter's registry name.")
      .def_property_readonly("params", &Filter::params,
                             "The full parameter set in force (defaults overlaid by the given).")
      .def_property_readonly(
          "state", &Filter::state,
          "Internal state after the last update, as a dict: quaternion, flags, initialised, "
          "and the filter's own internal states (the same names in C++: "
          "OrientationFilter::visit_internal_states): robust - bias, bias_sigma (rad/s), rest, "
          "heading_offset_rad, the learned field (mag_ref_norm, mag_ref_dip_rad, "
          "mag_ref_valid), mag_disturbed...; ekf1/ekf2 - the adaptive variances, residual "
          "norms, mag_model, covariance (4 x 4); mahony - integral_feedback; madgwick - none.")
      .def("__repr__", [](const Filter& f) { return "<mimu.Filter '" + f.name() + "'>"; });
}

}  // namespace mimu::py
