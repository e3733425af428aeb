// What a simulated node rides on: a rigid body whose orientation, body rate
// and position are known analytically at any time.
#pragma once

#include <memory>
#include <string>

#include "mimu/sim/kinematics.hpp"

namespace mimu::sim {

/// A rigid body moving in the ENU earth frame. rotation(t).w must be the exact
/// body-frame derivative of rotation(t).q (the kinematics.hpp helpers give
/// that); position(t) must be smooth, since the simulator differentiates it
/// twice for the linear acceleration.
class BodyMotion {
 public:
  virtual ~BodyMotion() = default;
  virtual RotState rotation(double t) const = 0;
  virtual Vec3 position(double t) const = 0;  // m, ENU, of the body's origin
  /// Both at once; bodies whose position needs the rotation anyway (a
  /// segment chain) override it to walk the chain once.
  virtual void pose(double t, RotState& rot, Vec3& pos) const {
    rot = rotation(t);
    pos = position(t);
  }
};

/// One sensor node: the body it is strapped to, how its sensor frame sits on
/// the body (rotation body -> sensor frame) and where (lever arm, body frame).
struct NodeMount {
  std::string name;
  std::shared_ptr<const BodyMotion> body;
  Quat mount = Quat(1, 0, 0, 0);
  Vec3 lever = Vec3::Zero();  // m, body frame
};

/// A body that never moves: the `static` scenario and the Allan tests.
class StaticMotion : public BodyMotion {
 public:
  StaticMotion(const Quat& q, const Vec3& p) : q_(q), p_(p) {}
  RotState rotation(double) const override { return fixed_rotation(q_); }
  Vec3 position(double) const override { return p_; }

 private:
  Quat q_;
  Vec3 p_;
};

}  // namespace mimu::sim
