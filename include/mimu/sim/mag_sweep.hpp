// A hand-held magnetometer calibration sweep: a person picks the board up and
// turns it continuously through every orientation (wrist roll, arm pitch,
// turning on the spot), never holding it still, with physiological tremor.
// This is the motion an in-field magnetometer calibration gets (a "figure
// eight" over the whole sphere), unlike the multi-pose sessions of
// HandheldMotion, which rest between gestures.
#pragma once

#include <cstdint>

#include "mimu/sim/motion.hpp"

namespace mimu::sim {

struct MagSweepParams {
  double initial_rest_s = 0.0;     // lying on the table before the pick-up (0: none)
  double ramp_s = 1.0;             // speed ramps in over this after the rest
  double peak_rate_rad_s = 3.0;    // about the largest rate of the sweep (~170 deg/s)
  double hand_tremor_rad = 0.002;  // physiological tremor, ~9 Hz per axis
  double lever_m = 0.12;           // board ahead of the wrist it turns about
  double arm_m = 0.08;             // slow arm translation amplitude, per axis
  Vec3 centre_m = Vec3(0, 0, 1.2);
};

/// Orientation Rz(psi) (x) Ry(theta) (x) Rx(phi) (x) exp(tremor): heading turns
/// and swings, pitch sweeps +-80 deg and roll +-170 deg, each a sum of two
/// sinusoids with seeded frequencies and phases, so the field direction in
/// the sensor frame visits the whole sphere. Every factor has its exact rate.
class MagSweepMotion : public BodyMotion {
 public:
  MagSweepMotion(const MagSweepParams& p, std::uint64_t seed);
  RotState rotation(double t) const override;
  Vec3 position(double t) const override;

 private:
  /// Sweep time tau(t) (0 during the rest, then ramping to t - rest), dtau/dt
  /// and its derivative.
  void warp(double t, double& tau, double& dtau, double& ddtau) const;
  struct Wave {
    double amp[2], freq[2], phase[2];
    double drift = 0;  // rad/s added linearly (the heading's turning on the spot)
    void eval(double tau, double& v, double& dv) const;
  };
  MagSweepParams p_;
  Wave psi_, theta_, phi_;
  Vec3 tremor_phase_ = Vec3::Zero(), arm_phase_ = Vec3::Zero(), arm_freq_ = Vec3::Zero();
  Quat q0_ = Quat(1, 0, 0, 0);
};

}  // namespace mimu::sim
