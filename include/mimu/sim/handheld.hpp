// The paper's hand-held platform (section 5, experiments 1, 3 and 4):
// gestures of varying speed between stable rest positions (the platform had
// 20), optional sudden fast movements and tremor-like vibration (4-12 Hz).
#pragma once

#include <cstdint>
#include <vector>

#include "mimu/sim/motion.hpp"

namespace mimu::sim {

struct Range {
  double lo = 0, hi = 0;
};

/// One span of tremor-like vibration: rotation and translation oscillating at
/// `frequency_hz`, faded in and out over `ramp_s`.
struct TremorEpisode {
  double t_start_s = 0, t_end_s = 0;
  double frequency_hz = 8.0;
  double angle_amplitude_rad = 0.0;  // per axis
  double linear_amplitude_m = 0.0;   // per axis
  double ramp_s = 0.3;
};

struct HandheldParams {
  int rest_positions = 20;              // the paper's platform
  double initial_rest_s = 3.0;          // the in-field gyro bias rest (section 4.2)
  Range rest_s{1.0, 3.0};               // time spent at each rest position
  Range gesture_s{0.6, 2.5};            // duration of a normal gesture
  double max_rate_rad_s = 7.0;          // peak rate cap of a normal gesture (~400 deg/s)
  double sudden_fraction = 0.0;         // share of gestures that are sudden
  Range sudden_s{0.15, 0.4};            // duration of a sudden movement
  double sudden_max_rate_rad_s = 26.0;  // ~1500 deg/s, inside the +-2000 deg/s range
  double max_tilt_rad = 1.05;           // rest positions tilt at most ~60 deg
  double workspace_m = 0.3;             // rest positions within +-this of the centre
  Vec3 centre_m = Vec3(0, 0, 1.0);      // a table-height workspace
  double wobble_rad = 0.15;             // off-axis curvature of gestures
  double hand_tremor_rad = 0.002;       // physiological tremor while hand-held (~9 Hz)
  // A sudden gesture ends with the platform set down hard: a short ringing
  // (tens of ms, tens of Hz) of position and orientation, what a 1 kHz
  // accelerometer resolves and a 100 Hz one aliases (Figure 8). Peak specific
  // force of the ringing; 0 turns impacts off.
  double impact_acc_m_s2 = 0.0;
  double impact_angle_rad = 0.005;    // peak angle of the rotational ringing
  double impact_hz = 60.0;            // ringing frequency
  double impact_rise_s = 0.004;       // time to the ringing's peak envelope
  std::vector<TremorEpisode> tremor;  // pathological tremor episodes
};

/// Gestures between rest positions, scheduled at construction from `seed`
/// until `duration_s`. Orientation: q_i (x) exp(s(u) r) (x) exp(wobble) (x)
/// exp(tremor), every factor with its exact rate.
class HandheldMotion : public BodyMotion {
 public:
  HandheldMotion(const HandheldParams& p, double duration_s, std::uint64_t seed);

  RotState rotation(double t) const override;
  Vec3 position(double t) const override;

  struct Pose {
    Quat q;
    Vec3 p;
  };
  struct Segment {
    double t0 = 0, duration = 0;  // a rest when from == to
    int from = 0, to = 0;
    Vec3 r = Vec3::Zero();  // rotation vector from q_from to q_to, body frame
    Vec3 wobble_axis = Vec3::Zero();
    Vec3 wobble_shift = Vec3::Zero();  // m, translation bump
    // On a rest that follows a sudden gesture: the landing's ringing,
    // position amplitude (m, per axis) and rotation axis times angle (rad).
    Vec3 impact_shift = Vec3::Zero();
    Vec3 impact_axis = Vec3::Zero();
  };
  const std::vector<Segment>& schedule() const { return segments_; }
  const std::vector<Pose>& poses() const { return poses_; }
  /// True while a gesture (not a rest) is under way at t.
  bool in_gesture(double t) const;
  /// Replaces the tremor episodes (e.g. placed on the rests of the schedule).
  void set_tremor(std::vector<TremorEpisode> episodes, std::uint64_t seed);

 private:
  const Segment& segment_at(double t) const;
  /// The landing ringing on rest `seg` at time t: envelope w(u) sin(2 pi f u)
  /// with w(u) = (u/u_p)^2 exp(2 (1 - u/u_p)), u = t - seg.t0, and its rate.
  /// w(0) = w'(0) = 0, so position, velocity and acceleration stay continuous.
  void impact_ringing(const Segment& seg, double t, double& v, double& dv) const;

  HandheldParams p_;
  std::vector<Pose> poses_;
  std::vector<Segment> segments_;
  std::vector<Vec3> tremor_phase_;  // per episode: phases of the three axes
  Vec3 hand_phase_ = Vec3::Zero();
};

}  // namespace mimu::sim
