#include "mimu/sim/optical.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "mimu/sim/random.hpp"

namespace mimu::sim {

OpticalTrack simulate_optical(const NodeMount& node, double duration_s, const OpticalParams& p,
                              std::uint64_t seed) {
  if (!(p.rate_hz > 0)) throw std::invalid_argument("simulate_optical: rate_hz must be > 0");
  if (!node.body) throw std::invalid_argument("simulate_optical: node has no body");
  Rng noise(seed, 401), occl(seed, 402);
  const Quat q_oe = math::quat_normalized<double>(p.world_from_enu);
  const Quat q_sm = math::quat_normalized<double>(p.sensor_from_marker);

  OpticalTrack out;
  out.rate_hz = p.rate_hz;
  // Frames on the optical clock tau_k = k / rate; frame k shows the instant
  // t = tau_k - offset, kept when it lies in the IMU's span.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto k0 = static_cast<std::int64_t>(std::ceil(p.clock_offset_s * p.rate_hz - 1e-9));
  const auto k1 =
      static_cast<std::int64_t>(std::floor((duration_s + p.clock_offset_s) * p.rate_hz + 1e-9));
  double occluded_until = -1.0;
  const double occl_prob = p.occlusions_per_s / p.rate_hz;  // per frame
  for (std::int64_t k = std::max<std::int64_t>(k0, 0); k <= k1; ++k) {
    const double tau = static_cast<double>(k) / p.rate_hz;
    const double t = tau - p.clock_offset_s;
    out.time_ns.push_back(std::llround(tau * 1e9));
    // Occlusion draws happen for every frame so that the noise stream does
    // not depend on them.
    if (occl.uniform() < occl_prob && t > occluded_until)
      occluded_until = t + occl.uniform(p.occlusion_s.lo, p.occlusion_s.hi);
    const Vec3 n(noise.normal(), noise.normal(), noise.normal());
    if (t < occluded_until) {
      out.quat.emplace_back(nan, nan, nan, nan);
      continue;
    }
    const RotState body = node.body->rotation(t);
    const Quat q_es = math::quat_multiply<double>(body.q, node.mount);
    Quat q = math::quat_multiply<double>(math::quat_multiply<double>(q_oe, q_es), q_sm);
    q = math::quat_multiply<double>(q, math::quat_from_rotation_vector<double>(n * p.noise_rad));
    if (q[0] < 0) q = -q;  // OptiTrack exports w >= 0
    out.quat.push_back(q);
  }
  return out;
}

}  // namespace mimu::sim
