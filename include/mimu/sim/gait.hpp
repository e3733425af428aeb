// A kinematic lower-body gait model for the paper's 7-node suit (section 3):
// pelvis, both thighs, shanks and feet, one node per segment.
//
// Joint angles (hip flexion and abduction, knee flexion, ankle dorsiflexion)
// follow smooth periodic curves of the gait phase shaped like published
// normative gait curves; the pelvis tilts, rolls and turns with the stride,
// bounces twice per stride and travels along a large circle so that the
// heading changes. Gait starts from quiet standing (the in-field gyro bias
// rest) and ramps up with a minimum-jerk profile. Every angle has an analytic
// rate (the stance leg's inverse kinematics a 10 us central difference,
// exact to far below the simulator's integration error), so segment rates
// match the orientations (kinematics.hpp).
//
// The feet stand on the ground. A foot's stance covers the first
// duty_factor of its stride (heel strike at its phase 0). Through it the
// ankle stays on a target fixed in the world (under the hip once the body is
// over the foot), rolled over the heel at the strike and over the toes at
// the push-off: the stance leg's hip and knee flexion come from the two-link
// inverse kinematics to that target from the pelvis, which keeps its smooth
// path, and the ankle angle from the foot's prescribed pitch; over the swing
// the angles blend back into the normative curves. The accelerometers then
// see a planted foot (specific force close to gravity) and a stance leg that
// carries the body. At touchdown the heel lands at touchdown_speed_m_s on
// the heel pad and shoe, which stop it within milliseconds: the short impact
// peak of a real foot IMU (Lafortune, Lake, Hennig 1996, "Differential shock
// transmission response of the human body to impact severity and lower limb
// posture", J Biomech 29(12):1531-1537, 1996:
// tibial peaks of 5-10 g running, higher at the foot, rise times of a few
// ms).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>

#include "mimu/sim/motion.hpp"

namespace mimu::sim {

enum class GaitKind { kWalking, kRunning };

struct GaitParams {
  GaitKind kind = GaitKind::kWalking;
  double stride_hz = 0.0;  // strides per second (0: 0.95 walking, 1.4 running)
  double speed_m_s = 0.0;  // forward speed (0: 1.3 walking, 3.2 running)
  double initial_rest_s = 3.0;
  double ramp_s = 2.0;         // from standing to full gait
  double path_radius_m = 8.0;  // the walkway is a large circle
  double thigh_m = 0.42, shank_m = 0.42, pelvis_half_width_m = 0.09, ankle_height_m = 0.08;
  /// Share of a stride a foot is on the ground (0: 0.6 walking, 0.33
  /// running). Walking stands about 60 % of the stride, with two double
  /// supports of 10 % (Perry & Burnfield, "Gait Analysis: Normal and
  /// Pathological Function", 2010); running at 3-3.5 m/s stands 0.2-0.25 s
  /// per step, about a third of a 1.4 Hz stride, with two flight phases
  /// (Novacheck 1998, "The biomechanics of running", Gait & Posture 7(1):
  /// 77-95, doi:10.1016/S0966-6362(97)00038-6).
  double duty_factor = 0.0;
  /// Vertical speed of the heel at touchdown, m/s (0: 0.25 walking, 0.6
  /// running), and the time the heel pad and shoe take to stop it, s. A
  /// heel lands at some tenths of a metre per second and the pad, compressed
  /// by millimetres, stops it within about ten milliseconds (Gefen,
  /// Megido-Ravid, Itzchak 2001, "In vivo biomechanical behavior of the
  /// human heel pad during the stance phase of gait", J Biomech 34(12):
  /// 1661-1665, doi:10.1016/S0021-9290(01)00143-9): the foot IMU's impact
  /// peak is about 1.9 x speed / heel_pad_s, 5-6 g walking, 14-15 g
  /// running, a few milliseconds long.
  double touchdown_speed_m_s = 0.0;
  double heel_pad_s = 0.008;
  /// A functional-calibration phase between the initial rest (the static
  /// N-pose) and the gait: hip flexion swings of the right then the left leg,
  /// then squats, then a short rest (functional_phase_s() long). Off by
  /// default: the built-in scenarios stay as they were.
  bool functional_calibration = false;
  /// Extra mounting rotation of every node on its segment, on top of the
  /// nominal strapping (scenario.cpp): a random axis and an angle uniform in
  /// [0.5, 1] x this, seeded. 0 (the default) leaves the mounts unchanged and
  /// unrecorded; above 0 the files record each node's mount (truth_mount).
  double mount_offset_deg = 0.0;
  /// Every node strapped at a uniformly random orientation on its segment
  /// (Shoemake's uniform quaternion, seeded on the mounts' own stream)
  /// instead of its nominal axes; recorded as truth_mount. Replaces the
  /// nominal mount and mount_offset_deg.
  bool mount_random = false;
  /// A stop and a walk on, as a subject told to stand still and then to
  /// walk again does: from stop_s the gait slows into the rest pose (the
  /// N-pose where the walk has brought it) over stop_ramp_s, and from
  /// restart_s it ramps up again over ramp_s, both with the minimum-jerk
  /// profile of the start, so that rates and accelerations stay continuous.
  /// The stop starts at full gait (no earlier than gait_start_s() + ramp_s)
  /// and the walk on once the stop has ended. Since the gait phase and the
  /// distance walked both follow the amplitude envelope's integral, once it
  /// is back at full gait the motion is the uninterrupted gait's, shifted in
  /// time (time_shift_s()). Infinite (the default): no stop, no walk on.
  double stop_s = std::numeric_limits<double>::infinity();
  double stop_ramp_s = 0.8;
  double restart_s = std::numeric_limits<double>::infinity();
};

/// Timing of the functional-calibration phase, seconds from its start.
struct FunctionalSchedule {
  double swing_s = 4.0, pause_s = 1.0, squat_s = 6.0, final_rest_s = 2.0;
  int swings = 3, squats = 3;
  double total_s() const { return 2 * swing_s + 2 * pause_s + squat_s + final_rest_s; }
};

/// Analytic joint angles of one leg (degrees, the gait model's own curves):
/// what the body layer's decomposition of the segment rotations must give.
struct LegAngles {
  double hip_flexion = 0, hip_abduction = 0, knee_flexion = 0, ankle_dorsiflexion = 0;
};

/// The 7 segments, in the order nodes are assigned to them (--nodes N takes
/// the first N).
inline constexpr int kSegmentCount = 7;
const std::array<std::string, kSegmentCount>& segment_names();

class GaitModel {
 public:
  GaitModel(const GaitParams& p, std::uint64_t seed);

  /// Orientation and rate of segment `seg` (0..6, segment_names() order).
  RotState segment_rotation(int seg, double t) const;
  /// Origin of the segment (pelvis: mid-hip; thigh: hip joint; shank: knee;
  /// foot: ankle), ENU, m.
  Vec3 segment_origin(int seg, double t) const { return segment_pose(seg, t, nullptr); }
  /// The origin, and the rotation into *rot when it is not null (one pass).
  Vec3 segment_pose(int seg, double t, RotState* rot) const;
  bool walking(double t) const { return t > p_.initial_rest_s; }
  const GaitParams& params() const { return p_; }
  /// Length of the functional-calibration phase (0 when it is off); it
  /// starts at params().initial_rest_s and the gait ramp starts after it.
  double functional_phase_s() const { return gait_start_s_ - p_.initial_rest_s; }
  double gait_start_s() const { return gait_start_s_; }
  /// The stop and walk-on times in effect (params().stop_s and restart_s
  /// moved to the earliest allowed; infinite without a stop).
  double stop_s() const { return stop_s_; }
  double restart_s() const { return restart_s_; }
  /// After the walk on, at full gait: the motion at t is the uninterrupted
  /// gait's at t - time_shift_s() (0 without a walk on).
  double time_shift_s() const;
  /// Hip, knee and ankle angles of leg `side` (0 right, 1 left) at t.
  LegAngles leg_angles(int side, double t) const;
  /// Whether foot `side` (0 right, 1 left) is on the ground at t (always,
  /// before the gait starts).
  bool stance(int side, double t) const;
  /// Every model keeps the gait phases of the last few times it was asked
  /// for on each thread (the segments of a chain ask for the same times);
  /// off, each is computed anew, to the same bits. For tests; per thread.
  static void set_phase_cache(bool on);

 private:
  // A value and its time derivative.
  struct Timed {
    double v = 0, d = 0;
  };
  struct Phase {
    double e, de;      // gait amplitude envelope and its rate
    double phi, dphi;  // gait phase in strides, and its rate
    double psi, dpsi;  // heading and its rate
    double s;          // distance travelled
    bool functional;   // inside the functional-calibration phase
    double hip[2], dhip[2], knee[2], dknee[2], ankle[2], dankle[2];  // rad, rad/s
    // The gait's hip and knee flexion of each leg, deg and deg/s: the
    // normative curves in swing, what holds the ankle on its stance target
    // in stance; the ankle's (dorsiflexion, then inversion and rotation,
    // the ISB ankle angles) what keeps the standing foot planted.
    Timed hip_flex[2], knee_flex[2], ankle_flex[2], ankle_inv[2], ankle_rot[2];
    // The pelvis (pelvis_rotation of the above), which every segment and
    // the legs' geometry start from.
    RotState pelvis;
  };
  void functional_angles(double t, Phase& ph) const;
  // A standing leg's inverse kinematics at the four neighbouring times of
  // its rates' five-point difference (the base phase there, and hip and
  // knee flexion, deg): the foot's own rates difference at the same times.
  struct StanceIk {
    Phase at[4];
    double hip[4], knee[4];
  };
  struct PhaseCache;
  static PhaseCache& thread_cache();
  // The phase and joint angles at t: all of them, or (seg >= 0) what that
  // segment's rotation needs (more, from the cache).
  Phase phase(double t, int seg = -1) const;
  Phase base_phase(double t) const;
  // The point on the walkway at ph, and the pelvis from it (height, bounce,
  // sway): apart, so that the legs' geometry is computed from differences
  // that stay exact on a walkway of any radius.
  Vec3 path_point(const Phase& ph) const;
  Vec3 pelvis_offset(const Phase& ph) const;
  // The walkway from distance from_m to to_m (a chord of the circle).
  Vec3 chord(double from_m, double to_m) const;
  // Where the standing ankle of leg `side` is at the time of `ph`, from
  // path_point(ph): its anchor, rolled over the heel at the strike and over
  // the toes at the push-off.
  Vec3 stance_target(const Phase& ph, int side) const;
  // Hip and knee flexion (deg) that put the ankle on stance_target, by the
  // two-link inverse kinematics in the thigh's swing plane.
  void stance_leg(const Phase& ph, int side, double& hip, double& knee) const;
  // The time at which the gait phase reaches phi (the inverse of the ramp).
  double time_at_phase(double phi) const;
  // The chain's pose from the nominal pelvis path, before the feet are
  // planted.
  Vec3 chain_pose(const Phase& ph, int seg, RotState* rot) const;
  // Where foot `side`'s ankle stands, foot flat, in the stance under way or
  // coming at gait phase phi: under its hip joint once the body is over the
  // foot; from the path point then, whose heading and distance it returns.
  Vec3 stance_anchor(int side, double phi, double* heading, double* distance) const;
  // Offset of the landing foot on the heel pad at t.
  Vec3 heel_pad(int side, double t, double phi) const;
  // How far foot `side` is held at its anchor: 1 in stance, 0 in mid-swing,
  // let go over the first `window` of a stride after the stance and caught
  // over the last.
  Timed stance_hold(const Phase& ph, int side, double window) const;
  // The window over which the joint angles pass between stance and swing.
  double swing_blend() const;
  // The standing foot's pitch, deg.
  Timed foot_pitch_deg(const Phase& ph, int side) const;
  // The ankle angles (deg) that plant foot `side` under its shank at ph.
  Vec3 planted_ankle(const Phase& ph, int side) const;
  // Leg `side`'s hip and knee into ph (its base phase at t), keeping the
  // stance leg's inverse kinematics in ik while it stands; then its ankle,
  // from ik (leg_phase first).
  void leg_phase(double t, Phase& ph, int side, StanceIk& ik) const;
  void foot_phase(Phase& ph, int side, const StanceIk& ik) const;
  // One leg's hip and knee values alone, from the inverse kinematics' values.
  void stance_leg_angles(const Phase& ph, int side, double ik_hip, double ik_knee, double& hip,
                         double& knee) const;
  RotState pelvis(const Phase& ph) const { return ph.pelvis; }
  RotState pelvis_rotation(const Phase& ph) const;
  // Hip, knee or ankle state of leg `side` (0 right, 1 left).
  RotState thigh(const Phase& ph, int side) const;
  RotState knee(const Phase& ph, int side) const;
  RotState ankle(const Phase& ph, int side) const;

  GaitParams p_;
  FunctionalSchedule fs_;
  // Tells this model's cached stance anchors from another's (gait.cpp).
  std::uint64_t id_ = 0;
  double gait_start_s_ = 0;
  double stop_s_ = std::numeric_limits<double>::infinity();
  double restart_s_ = std::numeric_limits<double>::infinity();
  // Seconds of full gait walked by t (the amplitude envelope's integral).
  double gait_integral(double t) const;
  double psi0_ = 0, sigma_ = 1;
  // The hip-to-ankle reach of a leg with the knee bent 20 and 3 deg, m.
  double reach_bent_ = 0, reach_straight_ = 0;
  Vec3 centre_ = Vec3::Zero();
};

/// One segment of a GaitModel as a BodyMotion.
class SegmentMotion : public BodyMotion {
 public:
  SegmentMotion(std::shared_ptr<const GaitModel> model, int seg)
      : model_(std::move(model)), seg_(seg) {}
  RotState rotation(double t) const override { return model_->segment_rotation(seg_, t); }
  Vec3 position(double t) const override { return model_->segment_origin(seg_, t); }
  void pose(double t, RotState& rot, Vec3& pos) const override {
    pos = model_->segment_pose(seg_, t, &rot);
  }

 private:
  std::shared_ptr<const GaitModel> model_;
  int seg_;
};

}  // namespace mimu::sim
