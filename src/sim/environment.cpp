#include "mimu/sim/environment.hpp"

#include <cmath>
#include <numbers>

namespace mimu::sim {

Vec3 dipole_field_ut(const Vec3& moment_am2, const Vec3& source, const Vec3& x) {
  const Vec3 r = x - source;
  const double d = r.norm();
  // Inside a 5 mm sphere the point-dipole model means nothing; keep it finite.
  const double dd = std::max(d, 5e-3);
  const Vec3 u = d > 0 ? Vec3(r / d) : Vec3(0, 0, 1);
  // mu0 / (4 pi) = 1e-7 T m / A = 0.1 uT m^3 / (A m^2).
  return 0.1 * (3.0 * moment_am2.dot(u) * u - moment_am2) / (dd * dd * dd);
}

Vec3 Disturbance::position_at(double t) const {
  const Vec3 dir = approach_dir.norm() > 0 ? Vec3(approach_dir.normalized()) : Vec3(0, 0, 1);
  const double ramp = std::max(1e-3, std::min(ramp_s, 0.5 * (t_end_s - t_start_s)));
  double away;  // 1: far, 0: at rest position
  if (t <= t_start_s || t >= t_end_s) {
    away = 1.0;
  } else if (t < t_start_s + ramp) {
    away = 1.0 - min_jerk((t - t_start_s) / ramp).s;
  } else if (t > t_end_s - ramp) {
    away = 1.0 - min_jerk((t_end_s - t) / ramp).s;
  } else {
    away = 0.0;
  }
  return position_m + dir * (approach_m * away);
}

void Environment::add_building_sources(const Vec3& centre, double extent_m, double variation_ut,
                                       int count, Rng& rng) {
  for (int i = 0; i < count; ++i) {
    const double a = rng.uniform(0, 2 * std::numbers::pi);
    const double r = extent_m * std::sqrt(rng.uniform());
    const Vec3 pos = centre + Vec3(r * std::cos(a), r * std::sin(a), 0) +
                     Vec3(0, 0, -centre.z() - rng.uniform(0.5, 1.5));
    Vec3 dir(rng.normal(), rng.normal(), rng.normal());
    dir.normalize();
    // Moment such that the field straight above the source, at the
    // workspace height, is about variation_ut: |B| ~ 0.1 m / d^3.
    const double d = centre.z() - pos.z();
    source_pos_m.push_back(pos);
    source_moment_am2.push_back(dir * (variation_ut * d * d * d / 0.1));
  }
}

Vec3 Environment::ambient_field(const Vec3& x) const {
  Vec3 b = field_ut;
  for (std::size_t i = 0; i < source_pos_m.size(); ++i)
    b += dipole_field_ut(source_moment_am2[i], source_pos_m[i], x) -
         dipole_field_ut(source_moment_am2[i], source_pos_m[i], variation_origin_m);
  return b;
}

Vec3 Environment::field(const Vec3& x, double t) const {
  Vec3 b = ambient_field(x);
  for (const Disturbance& d : disturbances) {
    if (!d.active(t)) continue;
    const Vec3 src = d.position_at(t);
    Vec3 m = d.moment_am2;
    if (d.kind == Disturbance::Kind::kFerrous) {
      // A highly permeable body in a field B0 acquires about the moment of a
      // sphere of the same volume: m = 3 V B0 / mu0 (soft iron: induced, so
      // it follows the ambient field and only bends and scales it a little).
      const double v = d.side_m * d.side_m * d.side_m;
      const double mu0 = 4e-7 * std::numbers::pi;
      m = 3.0 * v * ambient_field(src) * 1e-6 / mu0;
    }
    b += dipole_field_ut(m, src, x);
  }
  return b;
}

}  // namespace mimu::sim
