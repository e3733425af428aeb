#include "mimu/eval/offline.hpp"

#include <cmath>

#include "mimu/eval/node_front_end.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"

namespace mimu::eval {

namespace {

/// One causal pass over the recording through the node front end (the
/// hub's per-node chain), forward in time or backward (time reversed: the
/// gyro changes sign, accelerometer and magnetometer do not). Fills quat and
/// flags at the recording's sample indices; seed: what an earlier pass
/// learned, for the filter to start from.
template <typename T>
fusion::LearnedState<T> run_pass(const io::Recording& rec, const RunOptions& opt, bool backward,
                                 std::vector<Eigen::Vector4d>& quat,
                                 std::vector<std::uint32_t>& flags,
                                 const fusion::LearnedState<T>* seed = nullptr) {
  NodeFrontEndOptions fo;
  fo.filter = opt.filter;
  fo.params = opt.params;
  fo.use_magnetometer = opt.use_magnetometer;
  fo.static_gyro_bias = opt.static_gyro_bias;
  fo.repeated_mag_as_missing = opt.repeated_mag_as_missing;
  fo.gyro_bias_params = opt.gyro_bias_params;
  const std::size_t n = rec.size();
  fo.time_reversed = backward;
  fo.time_origin_ns = n ? rec.time_ns.back() : 0;
  auto front = opt.calibration ? std::make_unique<NodeFrontEnd<T>>(fo, *opt.calibration)
                               : std::make_unique<NodeFrontEnd<T>>(fo);
  // The backward pass starts from what the forward pass learned (bias,
  // magnetic reference) rather than from nothing.
  if (seed) front->filter().seed(*seed, backward);

  quat.resize(n);
  flags.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = backward ? n - 1 - k : k;
    front->update(rec.time_ns[i], rec.gyr[i], rec.acc[i], rec.mag[i], true);
    quat[i] = front->filter().quaternion().template cast<double>();
    flags[i] = front->filter().flags();
  }
  return front->filter().learned_state();
}

template <typename T>
io::Estimates run_typed(const io::Recording& rec, const RunOptions& opt) {
  io::Estimates est;
  est.filter = opt.filter;
  est.time_ns = rec.time_ns;
  const fusion::LearnedState<T> forward = run_pass<T>(rec, opt, false, est.quat, est.flags);
  if (!opt.offline) return est;

  // Offline: a backward pass too, and per sample a blend of the two. Each
  // pass is trusted by how long it has been running (capped at
  // kSettle): the forward one near the end, the backward one near the start,
  // both equally in between, so that their lags, of opposite sign, cancel.
  std::vector<Eigen::Vector4d> back;
  std::vector<std::uint32_t> back_flags;
  run_pass<T>(rec, opt, true, back, back_flags, &forward);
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
