// A rate table for gyroscope calibration (paper section 4.2: "the rate gyros
// are calibrated using a turn-table procedure"): the node, mounted on the
// table, turns about one axis at a time at a constant known rate, with
// minimum-jerk ramps between rests. The plateaus are the known rates
// calib::calibrate_gyroscope_turntable fits S^g and b_g to.
#pragma once

#include <vector>

#include "mimu/sim/motion.hpp"

namespace mimu::sim {

struct TurntableSpin {
  Vec3 axis = Vec3::UnitZ();  // unit, in the table (= node) frame
  double rate_rad_s = 1.0;    // plateau rate, signed
  double hold_s = 3.0;        // time at the plateau
  double ramp_s = 1.0;        // spin-up and spin-down each
  double rest_s = 1.0;        // at rest after the spin
};

/// A known plateau, trimmed by `margin_s` at both ends.
struct TurntablePlateau {
  double t_start_s = 0, t_end_s = 0;
  Vec3 rate = Vec3::Zero();  // rad/s, table frame
};

class TurntableMotion : public BodyMotion {
 public:
  /// Starts with `initial_rest_s` at rest in orientation q0 (table to ENU).
  TurntableMotion(std::vector<TurntableSpin> spins, double initial_rest_s, const Quat& q0,
                  const Vec3& position);
  RotState rotation(double t) const override;
  Vec3 position(double) const override { return pos_; }
  double duration() const { return end_; }
  std::vector<TurntablePlateau> plateaus(double margin_s = 0.2) const;

  /// The 12 spins of a classic schedule: +-x, +-y, +-z at rate_a and rate_b.
  static std::vector<TurntableSpin> six_axis_schedule(double rate_a, double rate_b);

 private:
  struct Step {
    TurntableSpin spin;
    double t0 = 0;
    Quat q_start;
  };
  std::vector<Step> steps_;
  Quat q0_;
  Vec3 pos_;
  double end_ = 0;
};

}  // namespace mimu::sim
