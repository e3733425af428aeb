// Soft-tissue wobble of a strapped sensor: the skin, muscle and strap under a
// node on a thigh or shank let it turn about the segment's long axis against
// the bone at 8-20 Hz, excited by the gait. On a real person (the qmt
// full-body recording, ../shared/data/qmt) the rate about each sensor's
// standing vertical, above 3 Hz, reads 288 deg/s RMS on the thighs and
// 179-186 on the shanks while walking, several times the flexion rate below
// 3 Hz; a rigid-body simulator has none of it.
//
// Modelled as a sum of sinusoids of the angle about the long axis, random
// frequencies in the band and random phases, scaled to a target RMS rate and
// switched on with a minimum-jerk ramp when the movement starts (a subject
// standing still does not wobble). The sensor then rides on the bone
// through the wobble: q_carrier = q_segment (x) q_wobble(t), and its lever
// arm swings about the bone with it.
#pragma once

#include <array>
#include <cmath>
#include <memory>
#include <numbers>
#include <vector>

#include "mimu/math/units.hpp"
#include "mimu/sim/motion.hpp"
#include "mimu/sim/random.hpp"
#include "mimu/sim/simulator.hpp"

namespace mimu::sim {

struct SoftTissueWobble {
  Vec3 axis = Vec3::UnitZ();  // unit, segment (body) frame: the long axis
  std::vector<double> freq_hz, amp_rad, phase_rad;
  double start_s = 0, ramp_s = 1;

  /// The wobble's rotation and its body rate at t.
  RotState at(double t) const;
  /// RMS of the rate at full amplitude, rad/s.
  double rms_rate_rad_s() const;
};

/// `components` sinusoids with frequencies uniform in [lo_hz, hi_hz], phases
/// uniform, equal angle amplitudes giving `rms_rate_rad_s` of rate RMS.
SoftTissueWobble draw_wobble(const Vec3& axis, double rms_rate_rad_s, double start_s, double ramp_s,
                             Rng& rng, int components = 4, double lo_hz = 8.0, double hi_hz = 20.0);

/// A body seen through a wobble: rotation body (x) wobble, the same origin.
class WobblingMotion : public BodyMotion {
 public:
  WobblingMotion(std::shared_ptr<const BodyMotion> body, SoftTissueWobble w)
      : body_(std::move(body)), w_(std::move(w)) {}
  RotState rotation(double t) const override { return compose(body_->rotation(t), w_.at(t)); }
  Vec3 position(double t) const override { return body_->position(t); }
  void pose(double t, RotState& rot, Vec3& pos) const override {
    body_->pose(t, rot, pos);
    rot = compose(rot, w_.at(t));
  }
  const SoftTissueWobble& wobble() const { return w_; }

 private:
  std::shared_ptr<const BodyMotion> body_;
  SoftTissueWobble w_;
};

/// RMS rate above 3 Hz about each sensor's standing vertical while walking
/// (58-74 s and 78-97 s), deg/s, measured on the qmt recording, in the gait
/// model's segment order (pelvis, thigh_r, shank_r, foot_r, thigh_l,
/// shank_l, foot_l); body_qmt_test measures them again from the file.
inline const std::array<double, 7>& qmt_soft_tissue_rms_dps();

/// Puts every node of a gait scenario (one node per segment, segment order)
/// on a wobble about its segment's superior axis (z of the gait model's
/// segment frame), `scale` x qmt_soft_tissue_rms_dps(), from `start_s`
/// (ramp 1 s), seeded on its own stream. Returns the wobbles, node order.
inline std::vector<SoftTissueWobble> add_soft_tissue_wobble(Scenario& sc, double scale,
                                                            double start_s, std::uint64_t seed);

// Definitions.

inline RotState SoftTissueWobble::at(double t) const {
  const Profile e = min_jerk((t - start_s) / ramp_s);
  if (e.s == 0 && e.ds == 0) return RotState{};
  double a = 0, da = 0;
  for (std::size_t i = 0; i < freq_hz.size(); ++i) {
    const double w = 2 * std::numbers::pi * freq_hz[i];
    a += amp_rad[i] * std::sin(w * t + phase_rad[i]);
    da += amp_rad[i] * w * std::cos(w * t + phase_rad[i]);
  }
  // angle = envelope(t) a(t): its rate carries the envelope's too.
  return axis_rotation(axis, e.s * a, e.s * da + e.ds / ramp_s * a);
}

inline double SoftTissueWobble::rms_rate_rad_s() const {
  double s = 0;
  for (std::size_t i = 0; i < freq_hz.size(); ++i) {
    const double r = amp_rad[i] * 2 * std::numbers::pi * freq_hz[i];
    s += 0.5 * r * r;  // distinct frequencies: the mean squares add
  }
  return std::sqrt(s);
}

inline SoftTissueWobble draw_wobble(const Vec3& axis, double rms_rate_rad_s, double start_s,
                                    double ramp_s, Rng& rng, int components, double lo_hz,
                                    double hi_hz) {
  SoftTissueWobble w;
  w.axis = axis.normalized();
  w.start_s = start_s;
  w.ramp_s = ramp_s;
  double sum_w2 = 0;
  for (int i = 0; i < components; ++i) {
    w.freq_hz.push_back(rng.uniform(lo_hz, hi_hz));
    w.phase_rad.push_back(rng.uniform(0, 2 * std::numbers::pi));
    const double om = 2 * std::numbers::pi * w.freq_hz.back();
    sum_w2 += om * om;
  }
  // rms^2 = sum (a om_i)^2 / 2 for one amplitude a.
  const double a = sum_w2 > 0 ? rms_rate_rad_s * std::sqrt(2.0 / sum_w2) : 0.0;
  w.amp_rad.assign(static_cast<std::size_t>(components), a);
  return w;
}

inline const std::array<double, 7>& qmt_soft_tissue_rms_dps() {
  static const std::array<double, 7> v = {17.0, 288.0, 179.0, 28.0, 288.0, 186.0, 35.0};
  return v;
}

inline std::vector<SoftTissueWobble> add_soft_tissue_wobble(Scenario& sc, double scale,
                                                            double start_s, std::uint64_t seed) {
  std::vector<SoftTissueWobble> out;
  Rng rng(seed, 320);
  for (std::size_t i = 0; i < sc.nodes.size(); ++i) {
    const double rms = scale * qmt_soft_tissue_rms_dps()[i % 7] * math::kRadPerDeg;
    SoftTissueWobble w = draw_wobble(Vec3::UnitZ(), rms, start_s, 1.0, rng);
    sc.nodes[i].body = std::make_shared<WobblingMotion>(sc.nodes[i].body, w);
    out.push_back(std::move(w));
  }
  return out;
}

}  // namespace mimu::sim
