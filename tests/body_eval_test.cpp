// Sensor-to-segment calibration and joint angles on a simulated walk with
// 10-20 degree mounting errors: the static calibration finds each segment's
// vertical, the functional one the whole frame, and the joint angles follow
// the truth (the figures of docs/body.md come from `mimu body eval`, longer).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "mimu/body/sim_eval.hpp"
#include "mimu/body/stance_tilt.hpp"
#include "mimu/math/units.hpp"
#include "mimu/sim/scenario.hpp"

namespace body_eval_test {

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// The lower-body suit walking, sampled at 200 Hz from a 2 kHz simulation,
// with the given seed and gait duration; tweak sets the rest.
template <typename Tweak>
mimu::body::SimSession walking_session(int seed, double walk_s, Tweak tweak) {
  mimu::body::SimSessionOptions o;
  o.scenario = "walking";
  o.seed = seed;
  o.rate_hz = 200;
  o.internal_rate_hz = 2000;
  o.walk_s = walk_s;
  tweak(o);
  return mimu::body::simulate_session(
      mimu::body::read_body_model(std::string(MIMU_SOURCE_DIR) + "/config/body/lower_body.json"),
      o);
}

// The lower-body suit running from the start of the gait (no functional
// phase), 20 deg mounting errors, sampled at 200 Hz from a 2 kHz simulation.
template <typename Tweak>
mimu::body::SimSession running_session(double walk_s, Tweak tweak) {
  return walking_session(1, walk_s, [&](mimu::body::SimSessionOptions& o) {
    o.scenario = "running";
    o.functional_phase = false;
    o.mount_offset_deg = 20;
    tweak(o);
  });
}

// A node's orientation RMSE against the truth from 1 s after full gait on.
double node_rmse_deg(const mimu::body::SimSession& s, std::size_t i) {
  const auto& n = s.nodes[i];
  const auto& truth = s.recordings[i].ref_quat;
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t k = 0; k < n.size(); ++k) {
    if (n.time_s[k] < s.full_gait_s + 1.0) continue;
    const double e = mimu::math::quat_angle_between<double>(n.quat[k], truth[k]) * kRadToDeg;
    sum += e * e;
    ++count;
  }
  return std::sqrt(sum / static_cast<double>(count));
}

const mimu::body::SimSession& session() {
  static const mimu::body::SimSession s =
      walking_session(5, 8, [](mimu::body::SimSessionOptions& o) { o.mount_offset_deg = 20; });
  return s;
}

// Soft-tissue wobble at the real qmt amplitudes (thighs 288 deg/s RMS above
// 3 Hz about the long axis) on top of the random 10-20 deg mounting errors.
const mimu::body::SimSession& soft_session() {
  static const mimu::body::SimSession s =
      walking_session(7, 20, [](mimu::body::SimSessionOptions& o) {
        o.mount_offset_deg = 20;
        o.soft_tissue_scale = 1.0;
      });
  return s;
}

double axis_error_deg(const mimu::body::Quatd& est, const mimu::body::Quatd& truth, int axis) {
  const Eigen::Vector3d a = mimu::math::rotation_matrix<double>(est).col(axis);
  const Eigen::Vector3d b = mimu::math::rotation_matrix<double>(truth).col(axis);
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * kRadToDeg;
}

// The functional phase's rates are exact derivatives of its rotations, as the
// gait's are (the simulator integrates the rate at 10 kHz and compares).
TEST(BodyEval, FunctionalPhaseRatesIntegrateToItsRotations) {
  for (const char* name : {"walking", "running"}) {
    auto c = mimu::sim::default_config(name);
    c.gait.functional_calibration = true;
    c.gait.mount_offset_deg = 20;
    c.duration_s = 23;  // the rest, the swings and squats, the ramp
    c.rate_hz = 100;
    const auto sc = mimu::sim::build_scenario(c);
    ASSERT_TRUE(sc.record_mounts);
    for (std::size_t node : {std::size_t{1}, std::size_t{5}}) {  // thigh_r, shank_l
      const auto o = mimu::sim::simulate_node(sc, node, mimu::sim::sim_options(c));
      EXPECT_LT(o.max_integration_error_rad, 1e-8) << name << " node " << node;
      ASSERT_TRUE(o.truth_mount);
      double peak = 0;
      for (const auto& w : o.truth_gyr) peak = std::max(peak, w.norm());
      EXPECT_GT(peak * kRadToDeg, 60.0) << name;  // the swings do move the leg
    }
  }
}

TEST(BodyEval, TheMountsAreRealisticallyOff) {
  const auto& s = session();
  // Against the model's nominal strapping every node is off by the 10-20 deg
  // offset and the scenario's own jitter of up to 5 deg.
  for (std::size_t i = 0; i < s.model.segments.size(); ++i) {
    const auto& seg = s.model.segments[i];
    const Eigen::Matrix3d r = mimu::math::rotation_matrix<double>(s.truth_segment_in_sensor[i]);
    const double ant = std::acos(std::clamp(r.col(0).dot(seg.node_anterior), -1.0, 1.0));
    const double sup = std::acos(std::clamp(r.col(1).dot(seg.node_superior), -1.0, 1.0));
    EXPECT_GT(std::max(ant, sup) * kRadToDeg, 5.0) << seg.name;
    EXPECT_LT(std::max(ant, sup) * kRadToDeg, 26.0) << seg.name;
  }
}

TEST(BodyEval, StaticPoseFindsEachSegmentsVertical) {
  const auto& s = session();
  const auto ev = mimu::body::evaluate_session(s, false);
  EXPECT_EQ(ev.calibration.method, "static");
  for (std::size_t i = 0; i < ev.calibration.segments.size(); ++i)
    EXPECT_LT(axis_error_deg(ev.calibration.segments[i].q_segment_in_sensor,
                             s.truth_segment_in_sensor[i], 1),
              1.0)
        << ev.calibration.segments[i].segment;
}

TEST(BodyEval, FunctionalCalibrationFindsTheWholeFrameAndAnglesFollowTruth) {
  const auto& s = session();
  const auto st = mimu::body::evaluate_session(s, false);
  const auto fn = mimu::body::evaluate_session(s, true);
  EXPECT_EQ(fn.calibration.method, "static+functional");
  for (std::size_t i = 0; i < fn.calibration.segments.size(); ++i) {
    EXPECT_TRUE(fn.calibration.segments[i].functional) << fn.calibration.segments[i].segment;
    EXPECT_LT(fn.mount_error_deg[i], 2.0) << fn.calibration.segments[i].segment;
  }
  for (const char* ch : {"hip_r.flexion", "hip_l.flexion", "knee_r.flexion", "knee_l.flexion"}) {
    EXPECT_LT(fn.find(ch)->rmse_deg, 3.0) << ch;
    EXPECT_LT(st.find(ch)->rmse_deg, 6.0) << ch;
  }
  // The functional axes remove the cross-talk of the static heading error.
  double st_worst = 0, fn_worst = 0;
  for (double m : st.mount_error_deg) st_worst = std::max(st_worst, m);
  for (double m : fn.mount_error_deg) fn_worst = std::max(fn_worst, m);
  EXPECT_LT(fn_worst, st_worst);
}

// With the wobble the functional calibration still finds every mounting (the
// joint-axis fit is low-passed below it) in 9D and the thighs', shanks' and
// feet's in 6D; the 6D pelvis, with no hinge and no shared heading to
// carry its neighbours' axes to it, from the gait's sideways sway. Every channel
// follows the truth within 3 deg RMSE with the default axial low-pass
// (6 Hz); without it (0) the axial rotations carry the wobble itself (the
// sensors turn by about 3 deg RMS about the long axis against the bone,
// which no orientation filter can tell from the bone's own turning).
TEST(BodyEval, SoftTissueWobbleAndRandomMountsIn9DAnd6D) {
  mimu::body::SimSession s = soft_session();
  for (const bool mag : {true, false}) {
    if (!mag) mimu::body::refuse_session(s, "robust", false);
    const auto fn = mimu::body::evaluate_session(s, true);
    const char* d = mag ? "9D" : "6D";
    for (std::size_t i = 0; i < fn.calibration.segments.size(); ++i) {
      std::printf("%s %-8s mount error %.2f deg, segment orientation RMSE %.2f deg\n", d,
                  fn.calibration.segments[i].segment.c_str(), fn.mount_error_deg[i],
                  fn.segment_error_deg[i]);
      // 6D pelvis: the gait's sway (1.80 deg).
      EXPECT_LT(fn.mount_error_deg[i], 2.0) << d << " " << fn.calibration.segments[i].segment;
    }
    // The wobble is 8-20 Hz, the joints' axial rotation in gait far below:
    // the 6 Hz zero-phase low-pass of the axial rotations (default) removes
    // most of it; taken segment by segment against the filtered parent, it
    // also takes the thigh's wobble out of the knee's other channels.
    const auto raw = mimu::body::evaluate_session(s, true, 0.0);
    for (const auto& e : fn.errors) {
      const double unfiltered = raw.find(e.channel)->rmse_deg;
      std::printf("%s %-26s RMSE %.2f deg (no axial low-pass: %.2f)\n", d, e.channel.c_str(),
                  e.rmse_deg, unfiltered);
      const bool axial = e.channel.find("internal_rotation") != std::string::npos;
      EXPECT_LT(e.rmse_deg, axial ? 1.0 : 3.0) << d << " " << e.channel;
      EXPECT_LT(unfiltered, 5.0) << d << " " << e.channel;
      if (axial) {
        EXPECT_LT(e.rmse_deg, unfiltered) << d << " " << e.channel;
      }
    }
  }
}

// Every node strapped at a uniformly random orientation, nothing known of
// the strapping (no node_axes): the static pose gives each segment's
// vertical, the knee and ankle axes the thighs', shanks' and feet's frames,
// and in 9D the thighs' axes through the N-pose the pelvis'. In 6D the
// pelvis' mediolateral line comes from the gait's sideways sway
// (calibration.cpp), its sign from the sway's phase against the hips (the
// pelvis moves over the standing foot).
TEST(BodyEval, UniformlyRandomMountsRecoveredWithoutNominalAxes) {
  mimu::body::SimSession s = walking_session(7, 20, [](mimu::body::SimSessionOptions& o) {
    o.mount_random = true;
    o.soft_tissue_scale = 1.0;
  });
  for (const auto& seg : s.model.segments) EXPECT_FALSE(seg.has_node_axes) << seg.name;
  for (const bool mag : {true, false}) {
    if (!mag) mimu::body::refuse_session(s, "robust", false);
    const auto fn = mimu::body::evaluate_session(s, true);
    const char* d = mag ? "9D" : "6D";
    for (std::size_t i = 0; i < fn.calibration.segments.size(); ++i) {
      const auto& sc = fn.calibration.segments[i];
      const double line =
          std::min(axis_error_deg(sc.q_segment_in_sensor, s.truth_segment_in_sensor[i], 2),
                   180.0 - axis_error_deg(sc.q_segment_in_sensor, s.truth_segment_in_sensor[i], 2));
      std::printf("%s %-8s mount error %.2f deg (z line %.2f), %s\n", d, sc.segment.c_str(),
                  fn.mount_error_deg[i], line, sc.frame_source.c_str());
      EXPECT_TRUE(sc.functional) << d << " " << sc.segment;
      EXPECT_LT(fn.mount_error_deg[i], 2.0) << d << " " << sc.segment;
    }
  }
}

// The robust filter's foot orientation in running, now that the simulated
// foot stands on the ground through its stance: on a straight walkway
// (radius 1 km) within the 5 deg goal. On the default 8 m circle every
// segment, the pelvis too, keeps about 5.5 deg: the centripetal
// acceleration turns with the heading, and an accelerometer-levelled
// filter cannot tell it from tilt (docs/experiments.md).
TEST(BodyEval, TheRunningFootIsTrackedOnAStraightPath) {
  const auto s =
      running_session(6, [](mimu::body::SimSessionOptions& o) { o.path_radius_m = 1000; });
  for (std::size_t i = 0; i < s.model.segments.size(); ++i) {
    const double rmse = node_rmse_deg(s, i);
    std::printf("running, straight: %-8s node orientation RMSE %.2f deg\n",
                s.model.segments[i].name.c_str(), rmse);
    EXPECT_LT(rmse, 5.0) << s.model.segments[i].name;
  }
}

// On the default 8 m circle the feet are levelled on their stances (the
// robust filter's stance-phase gravity update, which the body layer can turn
// on for the feet): the centripetal acceleration that keeps every other
// segment at about 5.5 deg is absent while a foot stands.
TEST(BodyEval, TheRunningFootIsTrackedOnTheCircleFromItsStances) {
  auto s =
      running_session(12, [](mimu::body::SimSessionOptions& o) { o.foot_stance_update = true; });
  std::vector<std::size_t> feet;
  for (std::size_t i = 0; i < s.model.segments.size(); ++i)
    if (s.model.segments[i].joint_type == mimu::body::JointType::kAnkle) feet.push_back(i);
  ASSERT_EQ(feet.size(), 2u);
  std::vector<double> with;
  for (std::size_t i : feet) with.push_back(node_rmse_deg(s, i));
  mimu::body::refuse_session(s, "robust", true, false);
  for (std::size_t j = 0; j < feet.size(); ++j) {
    const double without = node_rmse_deg(s, feet[j]);
    std::printf(
        "running, 8 m circle: %-8s node orientation RMSE %.2f deg (%.2f without the "
        "stance update)\n",
        s.model.segments[feet[j]].name.c_str(), with[j], without);
    EXPECT_LE(with[j], 5.0) << s.model.segments[feet[j]].name;
    EXPECT_LT(with[j], without - 1.0) << s.model.segments[feet[j]].name;
  }
}

// The stance tilt correction on a known lean: every segment's estimate
// tilted by the same 5 deg about a horizontal axis, the feet's sensors
// reading gravity in their true frames. Standing, the correction takes the
// lean out of every segment (within 0.05 deg after 1 s of stance) and keeps
// every relative orientation; with the feet turning at 60 deg/s (no
// stance) it holds what it has (nothing).
TEST(BodyEval, StanceTiltTakesACommonLeanOutOfTheChain) {
  const auto model =
      mimu::body::read_body_model(std::string(MIMU_SOURCE_DIR) + "/config/body/lower_body.json");
  const std::size_t n = model.segments.size();
  mimu::body::BodyCalibration cal;
  for (std::size_t i = 0; i < n; ++i) {
    mimu::body::SegmentCalibration c;
    c.segment = model.segments[i].name;
    // Each sensor turned on its segment differently.
    c.q_segment_in_sensor = mimu::math::quat_from_rotation_vector<double>(
        Eigen::Vector3d(0.1 * static_cast<double>(i), -0.2, 0.3));
    cal.segments.push_back(c);
  }
  const auto lean = mimu::math::quat_from_rotation_vector<double>(
      Eigen::Vector3d(std::cos(0.7), std::sin(0.7), 0) * (5.0 / kRadToDeg));
  std::vector<mimu::body::Quatd> truth(n);
  for (std::size_t i = 0; i < n; ++i)
    truth[i] = mimu::math::quat_from_rotation_vector<double>(
        Eigen::Vector3d(0.05 * static_cast<double>(i), 0.1, 1.0 + 0.2 * static_cast<double>(i)));
  const double g = mimu::math::kStandardGravity;
  for (const bool standing : {true, false}) {
    mimu::body::StanceTilt tilt(model, cal);
    ASSERT_EQ(tilt.feet().size(), 2u);
    EXPECT_EQ(tilt.corrected_segments(), n);
    std::vector<mimu::body::Quatd> q(n);
    std::vector<Eigen::Vector3d> gyr(n, Eigen::Vector3d(0, 0, standing ? 0.0 : 60.0 / kRadToDeg));
    std::vector<Eigen::Vector3d> acc(n);
    for (std::size_t i = 0; i < n; ++i) {
      // The sensor's true orientation and its reading of gravity.
      const auto q_sensor = mimu::math::quat_multiply<double>(
          truth[i], mimu::math::quat_conjugate<double>(cal.segments[i].q_segment_in_sensor));
      acc[i] = mimu::math::rotate_inverse<double>(q_sensor, Eigen::Vector3d(0, 0, g));
    }
    for (int k = 0; k < 200; ++k) {  // 1 s at 200 Hz
      for (std::size_t i = 0; i < n; ++i) q[i] = mimu::math::quat_multiply<double>(lean, truth[i]);
      tilt.update(k == 0 ? 0.0 : 0.005, q, gyr, acc);
    }
    for (std::size_t i = 0; i < n; ++i) {
      const double err = mimu::math::quat_angle_between<double>(q[i], truth[i]) * kRadToDeg;
      if (standing) {
        EXPECT_LT(err, 0.05) << model.segments[i].name;
        EXPECT_NEAR(
            mimu::math::quat_angle_between<double>(tilt.turn(i), mimu::body::Quatd(1, 0, 0, 0)) *
                kRadToDeg,
            5.0, 0.05);
      } else
        EXPECT_NEAR(err, 5.0, 1e-9) << model.segments[i].name;
      if (model.segments[i].parent < 0) continue;
      const auto p = static_cast<std::size_t>(model.segments[i].parent);
      const auto rel =
          mimu::math::quat_multiply<double>(mimu::math::quat_conjugate<double>(q[p]), q[i]);
      const auto rel_true =
          mimu::math::quat_multiply<double>(mimu::math::quat_conjugate<double>(truth[p]), truth[i]);
      EXPECT_LT(mimu::math::quat_angle_between<double>(rel, rel_true), 1e-9)
          << model.segments[i].name;
    }
  }
}

// The whole chain levelled from the feet's stances (stance_tilt.hpp, the
// default of evaluate_session) on the default 8 m circle: without it every
// segment leans towards the centre by about 5.5 deg (the centripetal
// acceleration in each filter's low-passed specific force), feet included;
// with it the feet come within the 5 deg goal, and because every segment of
// the chain turns by the same earth-frame rotation, no joint angle changes
// (the ankles within the 3 deg goal, as without).
TEST(BodyEval, TheRunningChainIsLevelledOnTheCircleFromTheFeetsStances) {
  const auto s = running_session(12, [](mimu::body::SimSessionOptions&) {});
  const auto with = mimu::body::evaluate_session(s, true);
  const auto without = mimu::body::evaluate_session(s, true, mimu::body::kDefaultAxialLowpassHz,
                                                    mimu::body::StanceTiltMode::kOff);
  for (std::size_t i = 0; i < s.model.segments.size(); ++i) {
    const auto& seg = s.model.segments[i];
    std::printf("running, 8 m circle: %-8s segment RMSE %.2f deg (%.2f without the stance tilt)\n",
                seg.name.c_str(), with.segment_error_deg[i], without.segment_error_deg[i]);
    if (seg.parent >= 0 && seg.joint_type == mimu::body::JointType::kAnkle) {
      EXPECT_LE(with.segment_error_deg[i], 5.0) << seg.name;
      EXPECT_LT(with.segment_error_deg[i], without.segment_error_deg[i] - 1.0) << seg.name;
    }
  }
  ASSERT_EQ(with.errors.size(), without.errors.size());
  for (std::size_t c = 0; c < with.errors.size(); ++c) {
    const auto& e = with.errors[c];
    if (e.channel.rfind("ankle", 0) == 0) {
      std::printf("running, 8 m circle: %-26s RMSE %.2f deg (%.2f without)\n", e.channel.c_str(),
                  e.rmse_deg, without.errors[c].rmse_deg);
      EXPECT_LT(e.rmse_deg, 3.0) << e.channel;
    }
    EXPECT_NEAR(e.rmse_deg, without.errors[c].rmse_deg, 0.01) << e.channel;
  }
}

// Through the whole chain (9D, static + functional calibration) on a
// straight run: the feet take the shanks' knee axes through the N-pose, not
// their own principal rate axes, which running turns about the long axis by
// 7 deg (the foot also inverts and rotates), so a foot's mounting is as good
// as its shank's and the foot segment meets the 5 deg goal.
TEST(BodyEval, TheRunningFeetThroughTheChainTakeTheShanksAxes) {
  const auto s = walking_session(1, 10, [](mimu::body::SimSessionOptions& o) {
    o.scenario = "running";
    o.path_radius_m = 1000;
  });
  const auto ev = mimu::body::evaluate_session(s, true);
  for (std::size_t i = 0; i < s.model.segments.size(); ++i) {
    if (s.model.segments[i].joint_type != mimu::body::JointType::kAnkle) continue;
    const auto shank = static_cast<std::size_t>(s.model.segments[i].parent);
    std::printf("running, straight: %-8s segment RMSE %.2f deg, mount error %.2f deg (%s %.2f)\n",
                s.model.segments[i].name.c_str(), ev.segment_error_deg[i], ev.mount_error_deg[i],
                s.model.segments[shank].name.c_str(), ev.mount_error_deg[shank]);
    EXPECT_LE(ev.segment_error_deg[i], 5.0) << s.model.segments[i].name;
    EXPECT_LE(ev.mount_error_deg[i], ev.mount_error_deg[shank] + 1.0) << s.model.segments[i].name;
  }
}

}  // namespace

}  // namespace body_eval_test
