// The world the nodes move in: gravity and the magnetic field, with its
// position-dependent indoor variation (the paper measured 25-88 uT indoors)
// and disturbances placed in time and space as in the paper's experiment 4:
// a ferrous block (soft iron: a small change of the field norm) and
// neodymium magnets (hard iron: sharp spikes of 100-500 uT).
#pragma once

#include <string>
#include <vector>

#include "mimu/sim/kinematics.hpp"
#include "mimu/sim/random.hpp"

namespace mimu::sim {

/// A magnetic dipole of moment m (A m^2) at position p: field in uT at x.
Vec3 dipole_field_ut(const Vec3& moment_am2, const Vec3& source, const Vec3& x);

/// A source brought near the workspace for a while. It rests at `position_m`
/// during [t_start_s + ramp_s, t_end_s - ramp_s] and is carried in from, and
/// out to, `approach_m` away along `approach_dir` during the ramps, so that
/// the field at a sensor rises with the 1/r^3 of a dipole.
struct Disturbance {
  enum class Kind { kMagnet, kFerrous };
  Kind kind = Kind::kMagnet;
  Vec3 position_m = Vec3::Zero();
  double t_start_s = 0, t_end_s = 0, ramp_s = 0.5;
  Vec3 approach_dir = Vec3(0, 0, 1);
  double approach_m = 1.5;
  Vec3 moment_am2 = Vec3(0, 0, 0.3);  // magnet only
  double side_m = 0.05;               // ferrous cube edge (the paper's 5 cm block)

  /// Where the source is at t (far away outside its interval).
  Vec3 position_at(double t) const;
  bool active(double t) const { return t > t_start_s && t < t_end_s; }
};

struct Environment {
  double gravity = 9.81;                   // m/s^2, specific force at rest points up
  Vec3 field_ut = Vec3(0.0, 19.0, -45.0);  // reference field, ENU (Berlin-like dip)
  /// Fixed building sources (steel in floor and walls) making the indoor
  /// field vary with position.
  std::vector<Vec3> source_pos_m, source_moment_am2;
  /// Where the building sources add nothing: the field there is exactly
  /// field_ut, so "north" of the truth frame is magnetic north where the
  /// session starts (as when the reference system is aligned there).
  Vec3 variation_origin_m = Vec3::Zero();
  std::vector<Disturbance> disturbances;

  /// Places `count` building sources around `centre` (up to `extent_m`
  /// horizontally, under the floor) whose field at the centre is about
  /// `variation_ut` each.
  void add_building_sources(const Vec3& centre, double extent_m, double variation_ut, int count,
                            Rng& rng);

  /// Undisturbed indoor field at x (reference plus building sources).
  Vec3 ambient_field(const Vec3& x) const;
  /// Full field at x and t, disturbances included (the m_n + d of Eq. 3).
  Vec3 field(const Vec3& x, double t) const;
  Vec3 gravity_up() const { return Vec3(0, 0, gravity); }
};

}  // namespace mimu::sim
