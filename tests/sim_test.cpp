// The simulator (sim), its writer and the Allan deviation (calib): ground
// truth consistent, noise terms recoverable, files deterministic and
// readable by the rest of mimu.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <numbers>
#include <sstream>

#include "mimu/calib/allan.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/sensor/calibration.hpp"
#include "mimu/sim/gait.hpp"
#include "mimu/sim/node_recording.hpp"
#include "mimu/sim/scenario.hpp"
#include "mimu/sim/soft_tissue.hpp"

namespace sim_test {

namespace fs = std::filesystem;
using namespace mimu;
using sim::Vec3;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

fs::path temp_dir() {
  const fs::path d = fs::temp_directory_path() / ("mimu_sim_test_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

sim::NodeOutput run(sim::ScenarioConfig c, std::size_t node = 0) {
  const sim::Scenario sc = sim::build_scenario(c);
  return sim::simulate_node(sc, node, sim::sim_options(c));
}

sim::ScenarioConfig config(const std::string& name, double duration, double rate = 1000) {
  sim::ScenarioConfig c = sim::default_config(name);
  c.duration_s = duration;
  c.rate_hz = rate;
  return c;
}

}  // namespace

// ---------------------------------------------------------------------------
// Ground truth

TEST(SimTruth, RateIntegratesToOrientation) {
  for (const char* name : {"handheld", "sudden", "tremor", "walking", "running"}) {
    sim::ScenarioConfig c = config(name, 12.0);
    const sim::Scenario sc = sim::build_scenario(c);
    for (std::size_t node : {std::size_t{0}, sc.nodes.size() - 1}) {
      const sim::NodeOutput o = sim::simulate_node(sc, node, sim::sim_options(c));
      // The 10 kHz RK4 integration of the truth rate agrees with the motion's
      // analytic orientation: the rate is the orientation's derivative. The
      // sudden scenario's landings ring at 60 Hz, where RK4's truncation
      // (h^4 times the fifth derivative) reaches ~1e-7 rad over a ringing; a
      // wrong rate formula would be off by orders of magnitude more.
      const double tol = std::string(name) == "sudden" ? 2e-7 : 1e-8;
      EXPECT_LT(o.max_integration_error_rad, tol) << name << " node " << node;
      // And integrating the 1 kHz truth samples (midpoint rate per step)
      // stays on the truth orientation to a small fraction of a degree.
      math::Quat<double> q = o.quat[0];
      double worst = 0;
      for (std::size_t k = 1; k < o.quat.size(); ++k) {
        const Vec3 w = 0.5 * (o.truth_gyr[k] + o.truth_gyr[k - 1]);
        q = math::quat_normalized<double>(math::quat_multiply<double>(
            q, math::quat_from_rotation_vector<double>(Vec3(w * 1e-3))));
        worst = std::max(worst, math::quat_angle_between<double>(q, o.quat[k]));
      }
      EXPECT_LT(worst, 0.05 * kDeg) << name << " node " << node;
    }
  }
}

// mount_random: every node at its own uniformly random orientation, far
// from the nominal strapping (a uniform rotation is 126 deg from any given
// one on average), recorded as the truth mount; the gait itself unchanged.
TEST(SimTruth, UniformlyRandomMounts) {
  sim::ScenarioConfig c = config("walking", 5.0, 100);
  const sim::Scenario nominal = sim::build_scenario(c);
  c.gait.mount_random = true;
  const sim::Scenario random = sim::build_scenario(c);
  ASSERT_EQ(random.nodes.size(), nominal.nodes.size());
  EXPECT_TRUE(random.record_mounts);
  double sum = 0, largest = 0;
  for (std::size_t i = 0; i < random.nodes.size(); ++i) {
    const double a =
        math::quat_angle_between<double>(random.nodes[i].mount, nominal.nodes[i].mount) / kDeg;
    sum += a;
    largest = std::max(largest, a);
    EXPECT_NEAR(random.nodes[i].mount.norm(), 1.0, 1e-12);
    for (std::size_t j = 0; j < i; ++j)
      EXPECT_GT(math::quat_angle_between<double>(random.nodes[i].mount, random.nodes[j].mount),
                1e-3);
  }
  std::printf("random mounts: %.1f deg from nominal on average, largest %.1f\n",
              sum / static_cast<double>(random.nodes.size()), largest);
  EXPECT_GT(largest, 60.0);
  for (double t : {1.0, 4.0}) {
    sim::RotState ra, rb;
    Vec3 pa, pb;
    nominal.nodes[2].body->pose(t, ra, pa);
    random.nodes[2].body->pose(t, rb, pb);
    EXPECT_LT(math::quat_angle_between<double>(ra.q, rb.q), 1e-12);
  }
}

// Soft-tissue wobble: the thigh sensor turns about the thigh's long axis on
// top of the gait, with an exact rate (the 10 kHz integration agrees), the
// RMS rate the real qmt thighs show, and not at all during the initial rest.
TEST(SimTruth, SoftTissueWobbleAboutTheLongAxis) {
  sim::ScenarioConfig c = config("walking", 20.0, 200);
  c.gait.mount_offset_deg = 20;
  const sim::Scenario rigid = sim::build_scenario(c);
  sim::Scenario soft = sim::build_scenario(c);
  const auto w = sim::add_soft_tissue_wobble(soft, 1.0, c.gait.initial_rest_s, c.seed);
  ASSERT_EQ(w.size(), soft.nodes.size());
  const std::size_t thigh = 1;
  EXPECT_NEAR(w[thigh].rms_rate_rad_s() / kDeg, sim::qmt_soft_tissue_rms_dps()[thigh], 1e-9);
  for (double f : w[thigh].freq_hz) {
    EXPECT_GE(f, 8.0);
    EXPECT_LE(f, 20.0);
  }
  const auto a = sim::simulate_node(rigid, thigh, sim::sim_options(c));
  const auto b = sim::simulate_node(soft, thigh, sim::sim_options(c));
  EXPECT_LT(b.max_integration_error_rad, 1e-8);
  // The long axis (z of the gait model's segment frame) in the sensor frame;
  // the wobble turns about it, so its rate adds to that component only.
  const Vec3 axis = math::rotate_inverse<double>(soft.nodes[thigh].mount, Vec3::UnitZ());
  double sum = 0, rest = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < a.truth_gyr.size(); ++k) {
    const double t = static_cast<double>(k) / c.rate_hz;
    const double d = b.truth_gyr[k].dot(axis) - a.truth_gyr[k].dot(axis);
    if (t < c.gait.initial_rest_s) rest = std::max(rest, std::abs(d));
    if (t > c.gait.initial_rest_s + 1.5) {
      sum += d * d;
      ++n;
      // Off the long axis the two agree to the wobble's small turn of the
      // perpendicular components.
      EXPECT_NEAR((b.truth_gyr[k] - b.truth_gyr[k].dot(axis) * axis).norm(),
                  (a.truth_gyr[k] - a.truth_gyr[k].dot(axis) * axis).norm(), 1e-6);
    }
  }
  EXPECT_LT(rest, 1e-12);
  EXPECT_NEAR(std::sqrt(sum / static_cast<double>(n)) / kDeg, sim::qmt_soft_tissue_rms_dps()[thigh],
              0.1 * sim::qmt_soft_tissue_rms_dps()[thigh]);
}

TEST(SimTruth, SpecificForceAtRestIsGravity) {
  for (const char* name : {"static", "handheld", "walking"}) {
    const sim::NodeOutput o = run(config(name, 2.0));
    for (std::size_t k = 0; k < o.truth_acc.size(); k += 97) {
      // Initial rest of every scenario: f = R^T g_up, pointing up.
      const Vec3 up = math::rotate<double>(o.quat[k], o.truth_acc[k]);
      EXPECT_NEAR(up.x(), 0.0, 1e-6) << name;
      EXPECT_NEAR(up.y(), 0.0, 1e-6) << name;
      EXPECT_NEAR(up.z(), 9.81, 1e-6) << name;
      EXPECT_NEAR(o.truth_gyr[k].norm(), 0.0, 1e-12) << name;
    }
  }
}

TEST(SimTruth, MovingAccelerationIsConsistentWithPosition) {
  // Specific force = R^T (a + g): rotate back, subtract g, and compare with
  // the second difference of the truth position (five points: the foot's
  // heel-strike transient lasts milliseconds, where the three-point
  // difference at 1 kHz is itself off by tenths of m/s^2).
  const sim::NodeOutput o = run(config("walking", 8.0), 3);  // a foot
  const double dt = 1e-3;
  double worst = 0, peak = 0;
  for (std::size_t k = 4000; k + 2 < o.truth_pos.size(); ++k) {
    const Vec3 a_fd = (-o.truth_pos[k + 2] + 16 * o.truth_pos[k + 1] - 30 * o.truth_pos[k] +
                       16 * o.truth_pos[k - 1] - o.truth_pos[k - 2]) /
                      (12 * dt * dt);
    const Vec3 a = math::rotate<double>(o.quat[k], o.truth_acc[k]) - Vec3(0, 0, 9.81);
    worst = std::max(worst, (a - a_fd).norm());
    peak = std::max(peak, a.norm());
  }
  EXPECT_GT(peak, 5.0);  // a foot in gait accelerates strongly
  EXPECT_LT(worst, 0.05);
}

// A stop and a walk on (the hub's simulated subject told to stand, then to
// walk): the readings follow the motion through both (the rate integrates
// to the orientation, the specific force is the position's second
// difference), the subject stands still in between, and once back at full
// pace the motion is the uninterrupted gait's shifted in time. A stream
// started in the middle reads the same truth as the whole run.
TEST(SimTruth, StopAndWalkOnFollowTheMotionAndRejoinTheGait) {
  sim::ScenarioConfig c = config("walking", 13.0);
  c.internal_rate_hz = 2000;  // the hub's rate (0.5 ms RK4: ~5e-8 rad in walking)
  c.gait.stop_s = 5.5;
  c.gait.restart_s = 7.5;
  const sim::Scenario sc = sim::build_scenario(c);
  const sim::NodeOutput o = sim::simulate_node(sc, 3, sim::sim_options(c));  // a foot
  EXPECT_LT(o.max_integration_error_rad, 1e-7);
  const double dt = 1e-3;
  double worst_acc = 0, rest_rate = 0, rest_force = 0, peak = 0;
  for (std::size_t k = 4000; k + 2 < o.truth_pos.size(); ++k) {
    const Vec3 a_fd = (-o.truth_pos[k + 2] + 16 * o.truth_pos[k + 1] - 30 * o.truth_pos[k] +
                       16 * o.truth_pos[k - 1] - o.truth_pos[k - 2]) /
                      (12 * dt * dt);
    const Vec3 a = math::rotate<double>(o.quat[k], o.truth_acc[k]) - Vec3(0, 0, 9.81);
    worst_acc = std::max(worst_acc, (a - a_fd).norm());
    peak = std::max(peak, a.norm());
    const double t = static_cast<double>(k) * dt;
    if (t > 6.31 && t < 7.49) {  // stopped (5.5 + 0.8 s) until the walk on
      rest_rate = std::max(rest_rate, o.truth_gyr[k].norm());
      rest_force = std::max(rest_force, a.norm());
    }
  }
  EXPECT_GT(peak, 5.0);
  EXPECT_LT(worst_acc, 0.05);
  EXPECT_LT(rest_rate, 1e-9);
  EXPECT_LT(rest_force, 1e-6);

  sim::GaitParams plain = c.gait;
  plain.stop_s = plain.restart_s = std::numeric_limits<double>::infinity();
  const sim::GaitModel stopped(c.gait, c.seed), walked(plain, c.seed);
  const double shift = stopped.time_shift_s();
  EXPECT_NEAR(shift, 7.5 - 5.5 + 0.5 * (2.0 - 0.8), 1e-12);
  double worst_q = 0, worst_w = 0, worst_p = 0;
  for (int seg = 0; seg < sim::kSegmentCount; ++seg)
    for (double t = 9.5 + 1.0 / 0.95 + 0.1; t < 13.0; t += 0.0173) {
      const auto a = stopped.segment_rotation(seg, t), b = walked.segment_rotation(seg, t - shift);
      worst_q = std::max(worst_q, math::quat_angle_between<double>(a.q, b.q));
      worst_w = std::max(worst_w, (a.w - b.w).norm());
      worst_p = std::max(
          worst_p, (stopped.segment_origin(seg, t) - walked.segment_origin(seg, t - shift)).norm());
    }
  EXPECT_LT(worst_q, 1e-9);
  EXPECT_LT(worst_w, 1e-6);
  EXPECT_LT(worst_p, 1e-9);

  sim::NodeStream stream(sc, 3, sim::sim_options(c), 5.0);
  double worst_stream = 0;
  for (std::size_t k = 5000; k < 6500; ++k) {
    const sim::NodeStream::Sample& s = stream.next();
    EXPECT_NEAR(s.t, static_cast<double>(k) * dt, 1e-9);
    worst_stream = std::max(worst_stream, math::quat_angle_between<double>(s.quat, o.quat[k]) +
                                              (s.truth_gyr - o.truth_gyr[k]).norm() +
                                              (s.truth_acc - o.truth_acc[k]).norm());
  }
  EXPECT_LT(worst_stream, 1e-6);
}

// A foot stands on the ground through its stance (a third of the running
// stride, 60 % of the walking one): its ankle still, the specific force at
// the foot node close to gravity once the foot is flat, and the
// accelerometer clipped at its +-16 g range only in a few impact and swing
// samples (the foot driven from a pelvis moving without stopping had 31 %
// of its samples clipped and peaks of 47 g).
TEST(SimTruth, TheFootStandsThroughItsStance) {
  for (const char* name : {"walking", "running"}) {
    sim::ScenarioConfig c = config(name, 10.0);
    c.internal_rate_hz = 2000;  // the truth rate's integration does not matter here
    const sim::Scenario sc = sim::build_scenario(c);
    const sim::NodeOutput o = sim::simulate_node(sc, 3, sim::sim_options(c));  // foot_r
    const sim::GaitModel m(c.gait, c.seed);
    const double range = sc.sensor.acc.range;
    std::size_t gait = 0, stance = 0, still = 0, near_g = 0, clipped = 0;
    double peak = 0;
    for (std::size_t k = 0; k < o.truth_acc.size(); ++k) {
      const double t = static_cast<double>(k) * 1e-3;
      // Whole strides of full gait, so that the stance's share is exact.
      const double t0 = m.gait_start_s() + m.params().ramp_s + 0.5;
      const double strides = std::floor((c.duration_s - 0.01 - t0) * m.params().stride_hz);
      if (t < t0 || t >= t0 + strides / m.params().stride_hz) continue;
      ++gait;
      const Vec3& f = o.truth_acc[k];
      peak = std::max(peak, f.norm());
      if (f.cwiseAbs().maxCoeff() >= range) ++clipped;
      if (!m.stance(0, t)) continue;
      ++stance;
      // The foot rolls over its heel, then stands flat, then rolls over its
      // toes: whichever of heel and toes is lower stays put.
      auto contact = [&](double tt) {
        sim::RotState r;
        const Vec3 ankle = m.segment_pose(3, tt, &r);
        const Vec3 heel = ankle + math::rotate<double>(r.q, Vec3(-0.05, 0, -0.08));
        const Vec3 toe = ankle + math::rotate<double>(r.q, Vec3(0.15, 0, -0.08));
        return heel[2] < toe[2] ? std::make_pair(0, heel) : std::make_pair(1, toe);
      };
      const auto a = contact(t - 1e-4), b = contact(t + 1e-4);
      if (a.first == b.first && (b.second - a.second).norm() / 2e-4 < 0.1) ++still;
      if (std::abs(f.norm() - 9.81) < 0.5 * 9.81) ++near_g;
    }
    const double share_stance = static_cast<double>(stance) / static_cast<double>(gait);
    const double share_still = static_cast<double>(still) / static_cast<double>(stance);
    const double share_g = static_cast<double>(near_g) / static_cast<double>(stance);
    const double share_clipped = static_cast<double>(clipped) / static_cast<double>(gait);
    std::printf(
        "%s foot: stance %.2f of the gait; of it, contact point still %.2f, specific force "
        "within 0.5 g of g %.2f; clipped %.4f of the gait, peak %.1f g\n",
        name, share_stance, share_still, share_g, share_clipped, peak / 9.81);
    const bool walk = std::string(name) == "walking";
    EXPECT_NEAR(share_stance, walk ? 0.60 : 0.33, 0.01) << name;
    EXPECT_GT(share_still, walk ? 0.95 : 0.75) << name;
    EXPECT_GT(share_g, walk ? 0.75 : 0.3) << name;
    EXPECT_LT(share_clipped, walk ? 0.001 : 0.03) << name;
    EXPECT_LT(peak, (walk ? 20.0 : 30.0) * 9.81) << name;
  }
}

TEST(SimTruth, PhaseCacheGivesTheUncachedBits) {
  // The gait model keeps the phases of recent times per thread; whatever
  // the order the segments, their rotations, poses and joint angles are
  // asked in (a chain in step, one segment alone, two models in turn), they
  // must be the bits computing each anew gives.
  struct Eval {
    std::vector<double> v;
    void add(const sim::RotState& r, const Vec3& p) {
      v.insert(v.end(), r.q.data(), r.q.data() + 4);
      v.insert(v.end(), r.w.data(), r.w.data() + 3);
      v.insert(v.end(), p.data(), p.data() + 3);
    }
  };
  auto bits_equal = [](const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
  };
  struct Restore {
    ~Restore() { sim::GaitModel::set_phase_cache(true); }
  } restore;
  std::vector<std::unique_ptr<sim::GaitModel>> models;
  for (const char* name : {"walking", "running"}) {
    for (int variant = 0; variant < 2; ++variant) {
      sim::GaitParams g = sim::default_config(name).gait;
      if (variant == 1) {
        // Functional calibration, then a stop and a walk on.
        g.functional_calibration = true;
        g.stop_s = 24.3;
        g.restart_s = 27.1;
      } else {
        g.stop_s = 7.2;  // a stop for good
      }
      models.push_back(std::make_unique<sim::GaitModel>(g, 7));
    }
  }
  const std::size_t n = models.size();
  std::vector<double> times;
  for (double t = 0; t < 32; t += 0.0173) times.push_back(t);
  // Every segment one time after another, the rotation then the pose, and
  // the leg angles: uncached, then cached segment by segment over all times
  // (each time asked for once per segment), then cached a chain in step
  // with the models in turn and every time asked for twice.
  auto evaluate = [&](const sim::GaitModel& m, double t, int seg, Eval& e) {
    sim::RotState r;
    const Vec3 p = m.segment_pose(seg, t, &r);
    e.add(m.segment_rotation(seg, t), p);
    e.add(r, m.segment_origin(seg, t));
  };
  auto legs = [](const sim::GaitModel& m, double t, Eval& e) {
    for (int side = 0; side < 2; ++side) {
      const sim::LegAngles a = m.leg_angles(side, t);
      e.v.insert(e.v.end(), {a.hip_flexion, a.hip_abduction, a.knee_flexion, a.ankle_dorsiflexion});
    }
  };
  // Model by model, segment by segment, then the legs' angles.
  auto model_by_model = [&](std::vector<Eval>& out) {
    for (std::size_t i = 0; i < n; ++i)
      for (int seg = 0; seg < sim::kSegmentCount; ++seg)
        for (double t : times) evaluate(*models[i], t, seg, out[i]);
    for (std::size_t i = 0; i < n; ++i)
      for (double t : times) legs(*models[i], t, out[i]);
  };
  std::vector<Eval> plain(n), by_segment(n), in_step(n);
  sim::GaitModel::set_phase_cache(false);
  model_by_model(plain);
  sim::GaitModel::set_phase_cache(true);
  model_by_model(by_segment);
  std::vector<Eval> twice(n);
  for (double t : times)
    for (int seg = sim::kSegmentCount - 1; seg >= 0; --seg)
      for (std::size_t i = 0; i < n; ++i) {
        evaluate(*models[i], t, seg, in_step[i]);
        evaluate(*models[i], t, seg, twice[i]);
      }
  for (std::size_t i = 0; i < n; ++i) {
    // in_step holds the segments' values time after time: the plain order
    // is segment after segment.
    Eval reordered;
    const std::size_t per = in_step[i].v.size() / times.size() / sim::kSegmentCount;
    for (int seg = 0; seg < sim::kSegmentCount; ++seg)
      for (std::size_t k = 0; k < times.size(); ++k) {
        const std::size_t at = (k * sim::kSegmentCount + (sim::kSegmentCount - 1 - seg)) * per;
        reordered.v.insert(reordered.v.end(), in_step[i].v.begin() + static_cast<long>(at),
                           in_step[i].v.begin() + static_cast<long>(at + per));
      }
    for (double t : times) legs(*models[i], t, reordered);
    EXPECT_TRUE(bits_equal(plain[i].v, by_segment[i].v)) << "model " << i;
    EXPECT_TRUE(bits_equal(plain[i].v, reordered.v)) << "model " << i;
    EXPECT_TRUE(bits_equal(in_step[i].v, twice[i].v)) << "model " << i;
  }
}

TEST(SimTruth, CalibrationRecoversTruth) {
  const sim::NodeOutput o = run(config("handheld", 5.0));
  double gyr_err = 0, acc_err = 0, gyr_raw = 0;
  for (std::size_t k = 0; k < o.gyr.size(); ++k) {
    gyr_err += (o.calibration.gyr.apply(o.gyr[k]) - o.truth_gyr[k]).squaredNorm();
    acc_err += (o.calibration.acc.apply(o.acc[k]) - o.truth_acc[k]).squaredNorm();
    gyr_raw += (o.gyr[k] - o.truth_gyr[k]).squaredNorm();
  }
  const double n = static_cast<double>(o.gyr.size());
  // What remains is noise (ICM-20602 at 1 kHz: 0.13 deg/s and 0.03 m/s^2
  // per axis) and a little drift; the raw readings carry the bias and scale.
  EXPECT_LT(std::sqrt(gyr_err / n), 0.4 * kDeg);
  EXPECT_LT(std::sqrt(acc_err / n), 0.08);
  EXPECT_GT(std::sqrt(gyr_raw / n), std::sqrt(gyr_err / n) * 1.5);
  EXPECT_FALSE(o.calibration.gyr.is_identity());
}

// ---------------------------------------------------------------------------
// Sensor errors

TEST(SimSensor, AllanRecoversNoiseDensityAndBiasInstability) {
  // A static log of the MPU-9150 model (datasheet noise densities; bias
  // instability as configured), quantised as the real converter does.
  sim::ScenarioConfig c = config("static", 2000.0, 250.0);
  c.sensor = *sim::sensor_preset("mpu9150");
  c.calibrated = true;
  c.internal_rate_hz = c.rate_hz;  // nothing moves
  const sim::NodeOutput o = run(c);
  for (int sensor = 0; sensor < 2; ++sensor) {
    const sim::TriadModel& m = sensor == 0 ? c.sensor.gyr : c.sensor.acc;
    for (int axis = 0; axis < 3; ++axis) {
      std::vector<double> y(o.gyr.size());
      for (std::size_t k = 0; k < y.size(); ++k) y[k] = (sensor == 0 ? o.gyr : o.acc)[k][axis];
      const calib::NoiseFit f = calib::fit_noise(calib::allan_deviation(y, c.rate_hz));
      EXPECT_NEAR(f.noise_density / m.noise_density, 1.0, 0.10) << sensor << " axis " << axis;
      // The accelerometer's floor lies beyond this log (white noise meets
      // it near tau = 100 s), so only the gyro's bias instability is tested.
      if (sensor == 0) {
        EXPECT_NEAR(f.bias_instability / m.bias_instability, 1.0, 0.10) << "axis " << axis;
      }
    }
  }
}

TEST(SimSensor, SaturationAndQuantisation) {
  sim::TriadModel m;
  m.range = 2000 * kDeg;
  m.lsb = kDeg / 16.4;
  const Eigen::Vector3d d = sim::digitise(Eigen::Vector3d(50.0, -50.0, 0.123), m);
  const double top = std::floor(m.range / m.lsb) * m.lsb;
  EXPECT_DOUBLE_EQ(d[0], top);
  EXPECT_DOUBLE_EQ(d[1], -top);
  EXPECT_LE(top, m.range);
  EXPECT_NEAR(d[2], 0.123, 0.5 * m.lsb);
  EXPECT_NEAR(std::remainder(d[2], m.lsb), 0.0, 1e-12);

  // In a simulation: sudden movements with a +-250 deg/s gyro clip at the
  // range, every reading is a whole number of counts.
  sim::ScenarioConfig c = config("sudden", 20.0);
  c.sensor.gyr.range = 250 * kDeg;
  const sim::NodeOutput o = run(c);
  const double gtop = std::floor(c.sensor.gyr.range / c.sensor.gyr.lsb) * c.sensor.gyr.lsb;
  int clipped = 0;
  double truth_peak = 0;
  for (std::size_t k = 0; k < o.gyr.size(); ++k) {
    truth_peak = std::max(truth_peak, o.truth_gyr[k].cwiseAbs().maxCoeff());
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(std::abs(o.gyr[k][i]), gtop + 1e-12);
      if (std::abs(o.gyr[k][i]) == gtop) ++clipped;
      ASSERT_NEAR(std::remainder(o.gyr[k][i], c.sensor.gyr.lsb), 0.0, 1e-9);
    }
  }
  EXPECT_GT(truth_peak, 300 * kDeg);
  EXPECT_GT(clipped, 10);
}

TEST(SimSensor, MagnetometerRateLeavesNanRows) {
  sim::ScenarioConfig c = config("handheld", 2.0);
  c.mag_rate_hz = 500;
  sim::NodeOutput o = run(c);
  for (std::size_t k = 0; k < o.mag.size(); ++k)
    ASSERT_EQ(std::isnan(o.mag[k][0]), k % 2 == 1) << "row " << k;
  c.mag_rate_hz = 300;
  o = run(c);
  std::size_t present = 0;
  for (const auto& m : o.mag) present += m.allFinite() ? 1 : 0;
  EXPECT_EQ(present, 600u);
  c.mag_rate_hz = 1000;
  o = run(c);
  for (const auto& m : o.mag) ASSERT_TRUE(m.allFinite());
}

// ---------------------------------------------------------------------------
// Environment

TEST(SimEnvironment, MagnetSpikesAndFerrousBlockBendsSlightly) {
  sim::ScenarioConfig c = config("magnetic", 60.0, 200.0);
  const sim::Scenario sc = sim::build_scenario(c);
  const sim::NodeOutput o = sim::simulate_node(sc, 0, sim::sim_options(c));
  int magnets = 0, blocks = 0;
  auto norm_at = [&](double t) {
    return o.truth_mag[static_cast<std::size_t>(std::llround(t * c.rate_hz))].norm();
  };
  for (const auto& d : sc.env.disturbances) {
    if (d.t_end_s >= c.duration_s) continue;
    const double before = norm_at(d.t_start_s - 0.05);
    const double during = norm_at(0.5 * (d.t_start_s + d.t_end_s));
    const double edge = norm_at(d.t_start_s + 0.3 * d.ramp_s);
    if (d.kind == sim::Disturbance::Kind::kMagnet) {
      ++magnets;
      // 100-500 uT at the sensor from the magnet; the ambient field is 25-88.
      EXPECT_GT(during - before, 80.0);
      EXPECT_LT(before, 88.0);
      // Sharp: a third into the approach it is still far (1/r^3), so the
      // norm is much closer to the ambient than to the peak.
      EXPECT_LT(edge - before, 0.2 * (during - before));
    } else {
      ++blocks;
      EXPECT_GT(std::abs(during - before), 0.3);
      EXPECT_LT(std::abs(during - before), 20.0);
    }
  }
  EXPECT_GE(magnets, 2);
  EXPECT_GE(blocks, 2);
}

TEST(SimEnvironment, IndoorFieldVariesWithPosition) {
  sim::ScenarioConfig c = config("walking", 30.0, 100.0);
  const sim::NodeOutput o = run(c);
  double lo = 1e9, hi = 0;
  for (const auto& m : o.truth_mag) {
    lo = std::min(lo, m.norm());
    hi = std::max(hi, m.norm());
  }
  EXPECT_GT(hi - lo, 1.0);
  EXPECT_GT(lo, 25.0);
  EXPECT_LT(hi, 88.0);
}

// ---------------------------------------------------------------------------
// Files

TEST(SimFiles, SameSeedSameBytesDifferentSeedDifferent) {
  const fs::path d = temp_dir();
  sim::ScenarioConfig c = config("handheld", 3.0);
  sim::write_simulated_hdf5((d / "a.hdf5").string(), run(c));
  sim::write_simulated_hdf5((d / "b.hdf5").string(), run(c));
  c.seed = 2;
  sim::write_simulated_hdf5((d / "c.hdf5").string(), run(c));
  const std::string a = read_bytes(d / "a.hdf5");
  EXPECT_GT(a.size(), 100000u);
  EXPECT_EQ(a, read_bytes(d / "b.hdf5"));
  EXPECT_NE(a, read_bytes(d / "c.hdf5"));
  fs::remove_all(d);
}

TEST(SimFiles, ReadBackAndEvaluate) {
  const fs::path d = temp_dir();
  const std::string cli = MIMU_CLI_PATH;
  const fs::path out = d / "hand.hdf5";
  const std::string cmd = cli + " simulate handheld --duration 20 --seed 5 -q -o " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;

  const io::Recording r = io::read_broad_hdf5(out.string());
  ASSERT_EQ(r.size(), 20000u);
  EXPECT_DOUBLE_EQ(r.sampling_rate_hz, 1000.0);
  EXPECT_TRUE(r.has_reference());
  EXPECT_TRUE(std::isnan(r.mag[1][0]));
  EXPECT_TRUE(r.mag[0].allFinite());
  EXPECT_EQ(r.movement.front(), 0);
  EXPECT_EQ(r.movement.back(), 1);
  EXPECT_EQ(r.time_ns[1], 1'000'000);

  // The calibration JSON next to it is the one the sensor layer reads, and
  // the same as the file's calib_* (the simulation is the same run).
  const sensor::NodeCalibration cal =
      sensor::read_calibration_json((d / "hand.calibration.json").string());
  sim::ScenarioConfig c = config("handheld", 20.0);
  c.seed = 5;
  const sim::NodeOutput o = run(c);
  EXPECT_TRUE(cal.gyr.scale_misalignment().isApprox(o.calibration.gyr.scale_misalignment(), 1e-12));
  EXPECT_TRUE(cal.mag.bias().isApprox(o.calibration.mag.bias(), 1e-12));
  EXPECT_EQ(r.gyr[12345], o.gyr[12345]);

  const fs::path log = d / "eval.txt";
  const std::string ev = cli + " eval --calibration " + (d / "hand.calibration.json").string() +
                         " " + out.string() + " > " + log.string() + " 2>&1";
  ASSERT_EQ(std::system(ev.c_str()), 0) << read_bytes(log);
  EXPECT_NE(read_bytes(log).find("hand"), std::string::npos);
  fs::remove_all(d);
}

TEST(SimFiles, MultiNodeFilesPerSegment) {
  const fs::path d = temp_dir();
  const std::string cmd = std::string(MIMU_CLI_PATH) +
                          " simulate walking --duration 1 --rate 100 -q -o " +
                          (d / "walk.hdf5").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  for (const auto& seg : sim::segment_names()) {
    EXPECT_TRUE(fs::exists(d / ("walk_" + seg + ".hdf5"))) << seg;
    EXPECT_TRUE(fs::exists(d / ("walk_" + seg + ".calibration.json"))) << seg;
  }
  fs::remove_all(d);
}

// ---------------------------------------------------------------------------
// Scenario files

namespace {
std::string scenario_error(const std::string& text) {
  const fs::path d = temp_dir();
  const fs::path p = d / "bad.json";
  std::ofstream(p) << text;
  try {
    (void)sim::read_scenario_json(p.string());
  } catch (const sim::ScenarioError& e) {
    return e.what();
  }
  return "(no error)";
}
}  // namespace

TEST(SimScenarioJson, ErrorsNameFileAndField) {
  std::string e = scenario_error(R"({"sensor": {"gyr": {"noise_densty": 1e-4}}})");
  EXPECT_NE(e.find("bad.json"), std::string::npos) << e;
  EXPECT_NE(e.find("sensor.gyr.noise_densty"), std::string::npos) << e;
  EXPECT_NE(e.find("noise_density"), std::string::npos) << e;  // lists the known names
  e = scenario_error(R"({"duration_s": "long"})");
  EXPECT_NE(e.find("'duration_s'"), std::string::npos) << e;
  e = scenario_error(
      R"({"scenario": "magnetic", "environment": {"disturbances": [{"type": "magnet", "position_m": [0, 0], "t_start_s": 1, "t_end_s": 2}]}})");
  EXPECT_NE(e.find("environment.disturbances[0].position_m"), std::string::npos) << e;
  e = scenario_error(R"({"scenario": "swimming"})");
  EXPECT_NE(e.find("'scenario'"), std::string::npos) << e;
  e = scenario_error(R"({"scenario": "walking", "nodes": 9})");
  EXPECT_NE(e.find("'nodes'"), std::string::npos) << e;
  e = scenario_error("{ not json");
  EXPECT_NE(e.find("not valid JSON"), std::string::npos) << e;
}

TEST(SimScenarioJson, FileDescribesScenarioAndSensor) {
  const fs::path d = temp_dir();
  const fs::path p = d / "s.json";
  std::ofstream(p) << R"({"scenario": "tremor", "duration_s": 4, "rate_hz": 200, "seed": 9,
    "sensor": {"preset": "mpu9150", "gyr": {"noise_density": 1e-4}},
    "motion": {"tremor": [{"t_start_s": 0.5, "t_end_s": 2.5, "frequency_hz": 6, "angle_amplitude_deg": 1}]}})";
  const sim::ScenarioConfig c = sim::read_scenario_json(p.string());
  EXPECT_EQ(c.scenario, "tremor");
  EXPECT_EQ(c.sensor.name, "MPU-9150");
  EXPECT_DOUBLE_EQ(c.sensor.gyr.noise_density, 1e-4);
  EXPECT_FALSE(c.auto_tremor);
  ASSERT_EQ(c.handheld.tremor.size(), 1u);
  const sim::NodeOutput o = run(c);
  EXPECT_EQ(o.gyr.size(), 800u);
  // 6 Hz, 1 deg tremor during the initial rest: the rate swings by tens of deg/s.
  double peak = 0;
  for (std::size_t k = 100; k < 500; ++k) peak = std::max(peak, o.truth_gyr[k].norm());
  EXPECT_GT(peak, 20 * kDeg);
  // The CLI reports a bad file by name and exits non-zero.
  std::ofstream(d / "bad.json") << R"({"nodes": "three"})";
  const std::string cmd = std::string(MIMU_CLI_PATH) + " simulate " + (d / "bad.json").string() +
                          " -o " + (d / "x.hdf5").string() + " > " + (d / "log.txt").string() +
                          " 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  const std::string log = read_bytes(d / "log.txt");
  EXPECT_NE(log.find("bad.json: field 'nodes'"), std::string::npos) << log;
  fs::remove_all(d);
}

// ---------------------------------------------------------------------------
// Allan deviation on exactly known processes

TEST(Allan, WhiteNoiseAndRandomWalk) {
  sim::Rng rng(42);
  const double rate = 100, n_dens = 0.01, k_rw = 0.002;
  std::vector<double> white(200000), walk(200000);
  double b = 0;
  for (std::size_t i = 0; i < white.size(); ++i) {
    white[i] = n_dens * std::sqrt(rate) * rng.normal();
    b += k_rw * std::sqrt(1.0 / rate) * rng.normal();
    walk[i] = b;
  }
  const calib::AllanCurve cw = calib::allan_deviation(white, rate);
  // At tau = 1 s the curve of white noise is N itself.
  for (std::size_t i = 0; i < cw.tau_s.size(); ++i)
    if (std::abs(cw.tau_s[i] - 1.0) < 1e-9) {
      EXPECT_NEAR(cw.adev[i] / n_dens, 1.0, 0.03);
    }
  const calib::NoiseFit fw = calib::fit_noise(cw);
  EXPECT_NEAR(fw.noise_density / n_dens, 1.0, 0.03);
  EXPECT_LT(fw.bias_instability, 0.1 * n_dens);
  const calib::NoiseFit fr = calib::fit_noise(calib::allan_deviation(walk, rate));
  EXPECT_NEAR(fr.random_walk / k_rw, 1.0, 0.15);
  EXPECT_THROW(calib::allan_deviation(std::vector<double>{1.0}, rate), std::invalid_argument);
}

}  // namespace sim_test
