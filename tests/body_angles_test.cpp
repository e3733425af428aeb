// Joint-angle decompositions: the ISB sequences recover known rotations with
// the documented signs, and on the gait model's true segment rotations they
// give the model's own analytic hip, knee and ankle angles. The 6D heading
// corrections of the arm (joint_heading.hpp) on synthetic arm movements.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mimu/body/joint_angles.hpp"
#include "mimu/body/joint_heading.hpp"
#include "mimu/body/range_of_motion.hpp"
#include "mimu/body/sim_eval.hpp"
#include "mimu/body/skeleton.hpp"
#include "mimu/sim/gait.hpp"

namespace body_angles_test {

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

TEST(BodyAngles, HingeFlexionIsContinuousBeyond180) {
  const Quatd prox = mimu::math::quat_normalized<double>(Quatd(0.8, 0.3, -0.4, 0.2));
  // Elbow flexion = a, knee flexion = -a: 200 deg reads 200, not -160.
  EXPECT_NEAR(
      mimu::body::joint_angles(JointType::kElbow, Side::kRight, prox, mul(prox, zxy(200, 0, 0)))
          .deg[0],
      200.0, 1e-9);
  EXPECT_NEAR(
      mimu::body::joint_angles(JointType::kKnee, Side::kLeft, prox, mul(prox, zxy(-190, 0, 0)))
          .deg[0],
      190.0, 1e-9);
  EXPECT_NEAR(
      mimu::body::joint_angles(JointType::kElbow, Side::kRight, prox, mul(prox, zxy(-80, 0, 0)))
          .deg[0],
      -80.0, 1e-9);
}

// An arm on config/body/upper_body.json, 100 Hz: the N-pose orientation of
// every segment is Rx(90 deg) (segment y up, z south in ENU).
struct ArmTable {
  mimu::body::BodyModel model =
      mimu::body::read_body_model(std::string(MIMU_SOURCE_DIR) + "/config/body/upper_body.json");
  mimu::body::SegmentOrientationTable t;
  std::size_t index(const std::string& n) const {
    for (std::size_t i = 0; i < model.segments.size(); ++i)
      if (model.segments[i].name == n) return i;
    throw std::runtime_error(n);
  }
  explicit ArmTable(double seconds) {
    t.rate_hz = 100;
    for (const auto& s : model.segments) t.names.push_back(s.name);
    const auto n = static_cast<std::size_t>(seconds * t.rate_hz);
    for (std::size_t k = 0; k < n; ++k) t.time_s.push_back(static_cast<double>(k) / t.rate_hz);
    t.quats.assign(model.segments.size(), std::vector<Quatd>(n, axis(0, 90)));
  }
  std::array<double, 3> angles(const std::string& joint_segment, std::size_t k) const {
    const std::size_t c = index(joint_segment);
    const auto& s = model.segments[c];
    return mimu::body::joint_angles(s.joint_type, s.side,
                                    t.quats[static_cast<std::size_t>(s.parent)][k], t.quats[c][k])
        .deg;
  }
};

// The forearm flexes and pronates (2 DoF) with its heading 25 deg off: the
// elbow's constraint (the upper arm's flexion axis perpendicular to the
// forearm's long axis) brings its flexion and carrying angle back, whatever
// the pronation; the hinge form (the forearm's z along the upper arm's)
// leaves the carrying angle 27 deg off here.
TEST(BodyAngles, ElbowHeadingFromTheTwoDofConstraint) {
  ArmTable a(60);
  const std::size_t f = a.index("forearm_r");
  std::vector<double> flexion;
  for (std::size_t k = 0; k < a.t.size(); ++k) {
    const double ts = a.t.time_s[k];
    const double flex = 60 + 40 * std::sin(2 * std::numbers::pi * ts / 3.0);
    const double pron = 40 + 30 * std::sin(2 * std::numbers::pi * ts / 7.0);
    flexion.push_back(flex);
    a.t.quats[f][k] = mul(axis(2, 25), mul(axis(0, 90), mul(axis(2, flex), axis(1, pron))));
  }
  mimu::body::JointHeadingOptions o;
  o.arm_swing_time_constant_s = 0;
  mimu::body::correct_joint_headings(a.model, a.t, o);
  double worst_flex = 0, worst_carry = 0;
  for (std::size_t k = a.t.size() - 1000; k < a.t.size(); ++k) {
    const auto e = a.angles("forearm_r", k);
    worst_flex = std::max(worst_flex, std::abs(e[0] - flexion[k]));
    worst_carry = std::max(worst_carry, std::abs(e[1]));
  }
  EXPECT_LT(worst_flex, 0.5);
  EXPECT_LT(worst_carry, 0.5);
}

// The upper arm swings in the sagittal plane, but its frame about the long
// axis is 50 deg off, and with it (through the N-pose) its heading: the
// swing reads as abduction. The shoulder's correction turns the swing back
// into flexion and keeps the internal rotation at its static value.
TEST(BodyAngles, ShoulderSwingTurnedIntoTheSagittalPlane) {
  ArmTable a(80);
  const std::size_t u = a.index("upper_arm_l"), fa = a.index("forearm_l");
  const double err = 50;
  std::vector<double> swing;
  for (std::size_t k = 0; k < a.t.size(); ++k) {
    const double ts = a.t.time_s[k];
    const double th = ts < 5 ? 0 : 15 * std::sin(2 * std::numbers::pi * ts / 1.1);
    swing.push_back(th);
    const Quatd truth = mul(axis(0, 90), axis(2, th));
    a.t.quats[u][k] = mul(axis(2, -err), mul(truth, axis(1, err)));
    a.t.quats[fa][k] = truth;  // the elbow straight, the forearm right
  }
  double before = 0;  // the abduction the swing shows before the correction
  for (std::size_t k = a.t.size() - 200; k < a.t.size(); ++k)
    before = std::max(before, std::abs(a.angles("upper_arm_l", k)[1]));
  EXPECT_GT(before, 8.0);
  const auto rep = mimu::body::correct_joint_headings(a.model, a.t);
  double worst_flex = 0, worst_abd = 0, worst_rot = 0;
  for (std::size_t k = a.t.size() - 1000; k < a.t.size(); ++k) {
    const auto s = a.angles("upper_arm_l", k);
    worst_flex = std::max(worst_flex, std::abs(s[0] - swing[k]));
    worst_abd = std::max(worst_abd, std::abs(s[1]));
    worst_rot = std::max(worst_rot, std::abs(s[2]));
  }
  EXPECT_LT(worst_flex, 1.0);
  EXPECT_LT(worst_abd, 1.0);
  EXPECT_LT(worst_rot, 1.0);
  bool reported = false;
  for (std::size_t j = 0; j < rep.joints.size(); ++j)
    if (rep.joints[j] == "shoulder_l") {
      reported = true;
      EXPECT_NEAR(std::abs(rep.final_deg[j]), err, 1.0);
    }
  EXPECT_TRUE(reported);
}

// The range-of-motion check on a two-segment arm: an elbow bent to 190 deg
// for 0.5 s and hyperextended by 30 deg for 0.1 s is named once, with both
// spells, the first one's time and the extreme value; the same arm within
// 0..150 deg is not named; the shoulder and the carrying angle are not
// checked.
TEST(BodyRangeOfMotion, NamesTheSpellsOutsideTheHumanRange) {
  const auto model =
      mimu::body::parse_body_model(nlohmann::json::parse(R"({"name": "arm", "segments": [
        {"name": "upper_arm_r", "node": "a", "offset_m": [0, 0, 0]},
        {"name": "forearm_r", "parent": "upper_arm_r", "joint": "elbow_r", "joint_type": "elbow",
         "side": "right", "offset_m": [0, -0.3, 0], "node": "b"}]})"),
                                   "arm");
  mimu::body::JointAngleTable t;
  t.channels = {"elbow_r.flexion", "elbow_r.carrying_angle", "elbow_r.pronation"};
  t.values.assign(3, {});
  for (int k = 0; k < 1000; ++k) {  // 100 Hz, 10 s
    t.time_s.push_back(k * 0.01);
    double flexion = 60;
    if (k >= 200 && k < 250) flexion = k < 220 ? 175 : 190;
    if (k >= 600 && k < 610) flexion = -30;
    t.values[0].push_back(flexion);
    t.values[1].push_back(40);
    t.values[2].push_back(0);
  }
  const auto v = mimu::body::check_range_of_motion(model, t);
  ASSERT_EQ(v.size(), 1u);
  EXPECT_EQ(v[0].channel, "elbow_r.flexion");
  EXPECT_EQ(v[0].spells, 2u);
  EXPECT_NEAR(v[0].seconds, 0.6, 1e-9);
  EXPECT_DOUBLE_EQ(v[0].first_from_s, t.time_s[200]);
  EXPECT_DOUBLE_EQ(v[0].first_to_s, t.time_s[249]);
  EXPECT_DOUBLE_EQ(v[0].extreme_deg, 190);
  EXPECT_DOUBLE_EQ(v[0].extreme_time_s, t.time_s[220]);
  EXPECT_DOUBLE_EQ(v[0].range.max_deg, 155 + mimu::body::kRangeOfMotionMarginDeg);
  const std::string text = mimu::body::describe(v[0]);
  EXPECT_NE(text.find("elbow_r.flexion"), std::string::npos) << text;
  EXPECT_NE(text.find("2 spells"), std::string::npos) << text;
  EXPECT_NE(text.find("190.0 deg at 2.20 s"), std::string::npos) << text;

  for (auto& x : t.values[0]) x = std::clamp(x, 0.0, 150.0);
  EXPECT_TRUE(mimu::body::check_range_of_motion(model, t).empty());
  EXPECT_FALSE(mimu::body::plausible_range(JointType::kShoulder, 0).has_value());
  EXPECT_FALSE(mimu::body::plausible_range(JointType::kElbow, 1).has_value());
}

}  // namespace

}  // namespace body_angles_test
