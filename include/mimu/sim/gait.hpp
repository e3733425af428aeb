// A kinematic lower-body gait model for the paper's 7-node suit (section 3):
// pelvis, both thighs, shanks and feet, one node per segment.
//
// Joint angles (hip flexion and abduction, knee flexion, ankle dorsiflexion)
// follow smooth periodic curves of the gait phase shaped like published
// normative gait curves; the pelvis tilts, rolls and turns with the stride,
// bounces twice per stride and travels along a large circle so that the
// heading changes. Gait starts from quiet standing (the in-field gyro bias
// rest) and ramps up with a minimum-jerk profile. Every angle has an analytic
// rate, so segment rates are exact (kinematics.hpp).
#pragma once

#include <array>
#include <cstdint>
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

 private:
  struct Phase {
    double e, de;      // gait amplitude envelope and its rate
    double phi, dphi;  // gait phase in strides, and its rate
    double psi, dpsi;  // heading and its rate
    double s;          // distance travelled
  };
  Phase phase(double t) const;
  RotState pelvis(const Phase& ph) const;
  // Hip, knee or ankle state of leg `side` (0 right, 1 left).
  RotState thigh(const Phase& ph, int side) const;
  RotState knee(const Phase& ph, int side) const;
  RotState ankle(const Phase& ph, int side) const;

  GaitParams p_;
  double psi0_ = 0, sigma_ = 1;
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
