// Joint-angle decompositions: the ISB sequences recover known rotations with
// the documented signs, and on the gait model's true segment rotations they
// give the model's own analytic hip, knee and ankle angles.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "mimu/body/joint_angles.hpp"
#include "mimu/body/sim_eval.hpp"
#include "mimu/sim/gait.hpp"

namespace {

using mimu::body::JointType;
using mimu::body::Quatd;
using mimu::body::Side;
constexpr double kDeg = std::numbers::pi / 180.0;

Quatd axis(int i, double deg) {
  Quatd q(std::cos(0.5 * deg * kDeg), 0, 0, 0);
  q[1 + i] = std::sin(0.5 * deg * kDeg);
  return q;
}
Quatd mul(const Quatd& a, const Quatd& b) {
  return mimu::math::quat_multiply<double>(a, b);
}
// Rz(a) Rx(b) Ry(c).
Quatd zxy(double a, double b, double c) {
  return mul(mul(axis(2, a), axis(0, b)), axis(1, c));
}

TEST(BodyAngles, CardanSequenceWithIsbSignsPerJoint) {
  const Quatd prox = mimu::math::quat_normalized<double>(Quatd(0.8, 0.3, -0.4, 0.2));
  const double a = 35, b = -8, c = 12;
  const Quatd dist = mul(prox, zxy(a, b, c));
  struct Case {
    JointType type;
    Side side;
    std::array<double, 3> expect;
  };
  const Case cases[] = {
      {JointType::kHip, Side::kRight, {a, b, c}},
      {JointType::kHip, Side::kLeft, {a, -b, -c}},
      {JointType::kKnee, Side::kRight, {-a, b, c}},
      {JointType::kKnee, Side::kLeft, {-a, -b, -c}},
      {JointType::kAnkle, Side::kLeft, {a, -b, -c}},
      {JointType::kShoulder, Side::kRight, {a, -b, c}},
      {JointType::kShoulder, Side::kLeft, {a, b, -c}},
      {JointType::kElbow, Side::kRight, {a, -b, c}},
      {JointType::kNeck, Side::kCentre, {-a, b, c}},
  };
  for (const Case& k : cases) {
    const auto got = mimu::body::joint_angles(k.type, k.side, prox, dist);
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(got.deg[static_cast<std::size_t>(i)], k.expect[static_cast<std::size_t>(i)], 1e-9)
          << mimu::body::joint_type_name(k.type) << " " << mimu::body::side_name(k.side) << " "
          << mimu::body::joint_channel_names(k.type)[static_cast<std::size_t>(i)];
  }
}

TEST(BodyAngles, ShoulderYxyRecoversPlaneElevationRotation) {
  const Quatd thorax = mimu::math::quat_normalized<double>(Quatd(0.9, -0.1, 0.3, 0.2));
  const double plane = 30, elevation = 70, rot = -25;
  const Quatd hum = mul(thorax, mul(mul(axis(1, plane), axis(0, elevation)), axis(1, rot)));
  const auto got = mimu::body::shoulder_yxy(thorax, hum);
  EXPECT_NEAR(got[0], plane, 1e-9);
  EXPECT_NEAR(got[1], elevation, 1e-9);
  EXPECT_NEAR(got[2], rot, 1e-9);
}

// The true segment rotations of the gait model, in ISB frames, decomposed.
TEST(BodyAngles, MatchTheGaitModelsAnalyticAngles) {
  for (auto kind : {mimu::sim::GaitKind::kWalking, mimu::sim::GaitKind::kRunning}) {
    mimu::sim::GaitParams p;
    p.kind = kind;
    p.functional_calibration = true;  // hip swings and squats too
    const mimu::sim::GaitModel m(p, 3);
    const Quatd to_isb = mimu::body::sim_to_isb();
    double worst_knee = 0, worst_ankle = 0, worst_hip = 0, worst_abd = 0, range_knee = 0;
    for (double t = 0; t < m.gait_start_s() + 10; t += 0.0131) {
      for (int side = 0; side < 2; ++side) {
        const Side s = side == 0 ? Side::kRight : Side::kLeft;
        const int thigh = 1 + 3 * side;
        auto seg = [&](int i) { return mul(m.segment_rotation(i, t).q, to_isb); };
        const auto truth = m.leg_angles(side, t);
        const auto hip = mimu::body::joint_angles(JointType::kHip, s, seg(0), seg(thigh));
        const auto knee = mimu::body::joint_angles(JointType::kKnee, s, seg(thigh), seg(thigh + 1));
        const auto ankle =
            mimu::body::joint_angles(JointType::kAnkle, s, seg(thigh + 1), seg(thigh + 2));
        // The model turns the hip as abduction then flexion (Rx(b) Rz(a) in
        // ISB axes); the ISB sequence is Z then X, so its angles are
        // atan2(sin a, cos b cos a) and asin(sin b cos a).
        const double f = truth.hip_flexion * kDeg, b = truth.hip_abduction * kDeg;
        const double flex = std::atan2(std::sin(f), std::cos(b) * std::cos(f)) / kDeg;
        const double abd = std::asin(std::sin(b) * std::cos(f)) / kDeg;
        worst_hip = std::max(worst_hip, std::abs(hip.deg[0] - flex));
        worst_abd = std::max(worst_abd, std::abs(-hip.deg[1] - abd));
        worst_knee = std::max(worst_knee, std::abs(knee.deg[0] - truth.knee_flexion));
        worst_ankle = std::max(worst_ankle, std::abs(ankle.deg[0] - truth.ankle_dorsiflexion));
        range_knee = std::max(range_knee, truth.knee_flexion);
      }
    }
    EXPECT_GT(range_knee, 60.0);  // swing and squats were covered
    EXPECT_LT(worst_knee, 1e-6);
    EXPECT_LT(worst_ankle, 1e-6);
    EXPECT_LT(worst_hip, 1e-6);
    EXPECT_LT(worst_abd, 1e-6);
  }
}

}  // namespace
