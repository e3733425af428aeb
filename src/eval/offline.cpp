#include "mimu/eval/offline.hpp"

#include "mimu/fusion/registry.hpp"
#include "mimu/math/euler.hpp"

namespace mimu::eval {

namespace {

template <typename T>
io::Estimates run_typed(const io::Recording& rec, const RunOptions& opt) {
  auto filter = fusion::make_filter<T>(opt.filter, opt.params);
  const bool use_bias =
      opt.static_gyro_bias.value_or(fusion::uses_static_gyro_bias_by_default(opt.filter));
  const bool skip_repeats = opt.repeated_mag_as_missing.value_or(
      fusion::skips_repeated_magnetometer_by_default(opt.filter));
  fusion::StaticGyroBias<T> bias(fusion::gyro_bias_params_from_json(opt.gyro_bias_params));

  io::Estimates est;
  est.filter = opt.filter;
  const std::size_t n = rec.size();
  est.time_ns = rec.time_ns;
  est.quat.resize(n);
  est.flags.resize(n);
  fusion::ImuSample<T> s;
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Vector3d gyr = rec.gyr[i], acc = rec.acc[i], mag = rec.mag[i];
    if (opt.calibration) {
      gyr = opt.calibration->gyr.apply(gyr);
      acc = opt.calibration->acc.apply(acc);
      mag = opt.calibration->mag.apply(mag);
    }
    s.t_ns = rec.time_ns[i];
    s.gyr = gyr.cast<T>();
    s.acc = acc.cast<T>();
    s.has_mag = opt.use_magnetometer && !rec.mag[i].array().isNaN().all();
    if (s.has_mag && skip_repeats && i > 0 && rec.mag[i] == rec.mag[i - 1]) s.has_mag = false;
    s.mag = mag.cast<T>();
    if (use_bias) {
      const T dt = i == 0 ? T(0) : T(static_cast<double>(s.t_ns - rec.time_ns[i - 1]) * 1e-9);
      s.gyr -= bias.update(s.gyr, s.acc, dt);
    }
    filter->update(s);
    est.quat[i] = filter->quaternion().template cast<double>();
    est.flags[i] = filter->flags();
  }
  return est;
}

}  // namespace

io::Estimates run_filter(const io::Recording& rec, const RunOptions& opt) {
  return opt.single_precision ? run_typed<float>(rec, opt) : run_typed<double>(rec, opt);
}

void express_estimates(io::Estimates& est, math::EarthFrame frame) {
  est.frame = math::earth_frame_name(frame);
  est.euler_zxy.resize(est.quat.size());
  constexpr double kDeg = 180.0 / M_PI;
  for (std::size_t i = 0; i < est.quat.size(); ++i) {
    est.quat[i] = math::express_in_frame<double>(est.quat[i], frame);
    const auto e = math::euler_zxy_from_quat<double>(est.quat[i]);
    est.euler_zxy[i] = Eigen::Vector3d(e.yaw * kDeg, e.pitch * kDeg, e.roll * kDeg);
  }
}

}  // namespace mimu::eval
