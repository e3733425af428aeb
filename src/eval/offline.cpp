#include "mimu/eval/offline.hpp"

#include <cmath>

#include "mimu/fusion/registry.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"

namespace mimu::eval {

namespace {

/// One causal pass over the recording, forward in time or backward (time
/// reversed: the gyro changes sign, accelerometer and magnetometer do not).
/// Fills quat and flags at the recording's sample indices.
template <typename T>
std::unique_ptr<fusion::OrientationFilter<T>> run_pass(
    const io::Recording& rec, const RunOptions& opt, bool backward,
    std::vector<Eigen::Vector4d>& quat, std::vector<std::uint32_t>& flags,
    const fusion::OrientationFilter<T>* seed = nullptr) {
  auto filter = fusion::make_filter<T>(opt.filter, opt.params);
  // The robust filter's backward pass starts from what the forward pass
  // learned (bias, magnetic reference) rather than from nothing.
  using Robust = fusion::RobustFilter<T>;
  if (auto* r = dynamic_cast<Robust*>(filter.get()); r && seed)
    if (auto* s = dynamic_cast<const Robust*>(seed)) r->seed_from(*s, backward);
  const bool use_bias =
      opt.static_gyro_bias.value_or(fusion::uses_static_gyro_bias_by_default(opt.filter));
  const bool skip_repeats = opt.repeated_mag_as_missing.value_or(
      fusion::skips_repeated_magnetometer_by_default(opt.filter));
  fusion::StaticGyroBias<T> bias(fusion::gyro_bias_params_from_json(opt.gyro_bias_params));

  const std::size_t n = rec.size();
  quat.resize(n);
  flags.resize(n);
  const std::int64_t t_end = n ? rec.time_ns.back() : 0;
  fusion::ImuSample<T> s;
  std::int64_t prev_t = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = backward ? n - 1 - k : k;
    // A gyro sample is the rate over the interval that ends at its time
    // stamp (the forward pass integrates gyr[i] from t[i-1] to t[i]). Going
    // back from t[i+1] to t[i] crosses the interval of gyr[i+1], not of
    // gyr[i]: taking gyr[i] there would put the backward pass one sample
    // early, which on BROAD cost it 0.35 deg of inclination.
    const std::size_t gi = backward && i + 1 < n ? i + 1 : i;
    Eigen::Vector3d gyr = rec.gyr[gi], acc = rec.acc[i], mag = rec.mag[i];
    if (opt.calibration) {
      gyr = opt.calibration->gyr.apply(gyr);
      acc = opt.calibration->acc.apply(acc);
      mag = opt.calibration->mag.apply(mag);
    }
    s.t_ns = backward ? t_end - rec.time_ns[i] : rec.time_ns[i];
    s.gyr = (backward ? -gyr : gyr).cast<T>();
    s.acc = acc.cast<T>();
    s.has_mag = opt.use_magnetometer && !rec.mag[i].array().isNaN().all();
    // A held row repeats the sample before it in recording order; in a
    // backward pass the last row of a run of equal rows is met first.
    const std::size_t j = backward ? i + 1 : i - 1;
    if (s.has_mag && skip_repeats && k > 0 && rec.mag[i] == rec.mag[j]) s.has_mag = false;
    s.mag = mag.cast<T>();
    if (use_bias) {
      const T dt = k == 0 ? T(0) : T(static_cast<double>(s.t_ns - prev_t) * 1e-9);
      s.gyr -= bias.update(s.gyr, s.acc, dt);
    }
    prev_t = s.t_ns;
    filter->update(s);
    quat[i] = filter->quaternion().template cast<double>();
    flags[i] = filter->flags();
  }
  return filter;
}

template <typename T>
io::Estimates run_typed(const io::Recording& rec, const RunOptions& opt) {
  io::Estimates est;
  est.filter = opt.filter;
  est.time_ns = rec.time_ns;
  const auto forward = run_pass<T>(rec, opt, false, est.quat, est.flags);
  if (!opt.offline) return est;

  // Offline: a backward pass too, and per sample a blend of the two. Each
  // pass is trusted by how long it has been running (capped at
  // kSettle): the forward one near the end, the backward one near the start,
  // both equally in between, so that their lags, of opposite sign, cancel.
  std::vector<Eigen::Vector4d> back;
  std::vector<std::uint32_t> back_flags;
  run_pass<T>(rec, opt, true, back, back_flags, forward.get());
  constexpr double kSettle = 10.0;  // s
  const std::size_t n = rec.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double since_start = static_cast<double>(rec.time_ns[i] - rec.time_ns.front()) * 1e-9;
    const double to_end = static_cast<double>(rec.time_ns.back() - rec.time_ns[i]) * 1e-9;
    const double wf = std::min(since_start, kSettle) + 1e-9, wb = std::min(to_end, kSettle) + 1e-9;
    Eigen::Vector4d qb = back[i];
    if (qb.dot(est.quat[i]) < 0) qb = -qb;  // the same rotation, nearer sign
    // Normalised linear blend: slerp to second order for estimates degrees apart.
    const Eigen::Vector4d qf = est.quat[i];
    Eigen::Vector4d q = math::quat_normalized<double>((wf * qf + wb * qb) / (wf + wb));
    if (opt.offline_heading_forward) {
      // Inclination from the blend, heading (the turn about the vertical)
      // from the forward pass: the twist about ENU z of q_f (x) conj(q).
      const Eigen::Vector4d d = math::quat_multiply<double>(qf, math::quat_conjugate<double>(q));
      const double tw = std::hypot(d[0], d[3]);
      if (tw > 1e-12)
        q = math::quat_multiply<double>(Eigen::Vector4d(d[0] / tw, 0, 0, d[3] / tw), q);
    }
    est.quat[i] = q;
    est.flags[i] |= back_flags[i];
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
  for (std::size_t i = 0; i < est.quat.size(); ++i) {
    est.quat[i] = math::express_in_frame<double>(est.quat[i], frame);
    const auto e = math::euler_zxy_from_quat<double>(est.quat[i]);
    est.euler_zxy[i] = Eigen::Vector3d(e.yaw * math::kDegPerRad, e.pitch * math::kDegPerRad,
                                       e.roll * math::kDegPerRad);
  }
}

}  // namespace mimu::eval
