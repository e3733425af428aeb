// The robust filter on exact synthetic motion: tracking in float and double,
// 6D and 9D modes, gyro-bias estimation, rate independence of its time
// constants, magnetic disturbance flags and ride-through, heading reset,
// impacts and bad input; every filter's state()/set_state(), introspection
// and seeding.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "mimu/fusion/registry.hpp"
#include "test_motion.hpp"

namespace mimu {
namespace fusion_robust_test {
namespace {

using testing::Quatd;
using testing::TruthSample;
using testing::Vec3d;

constexpr double kDeg = 180.0 / M_PI;
constexpr double kRad = M_PI / 180.0;

Vec3d wobble(double t) {
  return Vec3d(0.8 * std::sin(1.3 * t), 0.6 * std::cos(0.7 * t), 0.9 * std::sin(0.5 * t + 1.0));
}

/// Rest for `rest_s`, then the wobble.
Vec3d rest_then_wobble(double t, double rest_s) {
  return t < rest_s ? Vec3d::Zero() : wobble(t - rest_s);
}

using testing::cast_sample;

double angle_deg(const Eigen::Vector4d& a, const Quatd& b) {
  return math::quat_angle_between<double>(a, b) * kDeg;
}

/// Heading of the error between estimate and truth (rotation about the
/// vertical of q_true q_est^-1), in degrees.
double heading_error_deg(const Eigen::Vector4d& est, const Quatd& truth) {
  const Quatd e = math::quat_multiply<double>(truth, math::quat_conjugate<double>(est));
  return 2.0 * std::atan2(e[3], e[0]) * kDeg;
}

/// Inclination error: angle between the estimated and true vertical.
double inclination_error_deg(const Eigen::Vector4d& est, const Quatd& truth) {
  const Vec3d up(0, 0, 1);
  const Vec3d a = math::rotate_inverse<double>(est, up),
              b = math::rotate_inverse<double>(truth, up);
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * kDeg;
}

struct RunStats {
  double max_after = 0;  // largest total error after the skipped part
  double rms_after = 0;
  double max_incl = 0;
};

template <typename T>
RunStats run(fusion::RobustFilter<T>& f, const std::vector<TruthSample>& data, double skip_s) {
  RunStats st;
  double sum = 0;
  std::size_t n = 0;
  for (const auto& ts : data) {
    f.update(cast_sample<T>(ts.sample));
    if (static_cast<double>(ts.sample.t_ns) * 1e-9 < skip_s) continue;
    const Eigen::Vector4d q = f.quaternion().template cast<double>();
    const double e = angle_deg(q, ts.q);
    st.max_after = std::max(st.max_after, e);
    st.max_incl = std::max(st.max_incl, inclination_error_deg(q, ts.q));
    sum += e * e;
    ++n;
  }
  st.rms_after = std::sqrt(sum / static_cast<double>(std::max<std::size_t>(n, 1)));
  return st;
}

template <typename T>
class RobustTyped : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(RobustTyped, Scalars);

TYPED_TEST(RobustTyped, TracksNoisyMotionIn9D) {
  const auto data = testing::simulate(math::quat_normalized<double>(Quatd(0.9, 0.1, -0.3, 0.2)),
                                      wobble, 60.0, 200.0, 0.01, 0.5);
  fusion::RobustFilter<TypeParam> f;
  const auto st = run(f, data, 2.0);
  // Bounds: measured 1.11 and 0.62 degrees (gyro noise ten times the
  // MPU-9150's density), with a margin.
  EXPECT_LT(st.max_after, 1.4);
  EXPECT_LT(st.rms_after, 0.75);
}

TYPED_TEST(RobustTyped, EstimatesAConstantGyroBiasAtRest) {
  const Vec3d bias(0.4 * kRad, -0.3 * kRad, 0.5 * kRad);
  // Gyro noise twice the MPU-9150's density (0.005 deg/s/sqrt(Hz)).
  const double sigma = 2 * 0.005 * kRad * std::sqrt(200.0);
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) { return rest_then_wobble(t, 10); }, 40.0, 200.0, sigma, 0.3);
  for (auto& ts : data) ts.sample.gyr += bias;
  fusion::RobustFilter<TypeParam> f;
  // After 8 s at rest, before any motion.
  for (const auto& ts : data) {
    f.update(cast_sample<TypeParam>(ts.sample));
    if (ts.sample.t_ns >= 8'000'000'000) break;
  }
  EXPECT_TRUE(f.state().rest);
  EXPECT_TRUE(f.flags() & fusion::kFlagRest);
  EXPECT_LT((f.state().bias.template cast<double>() - bias).norm() * kDeg, 0.02);
  EXPECT_LT(f.state().bias_sigma.template cast<double>().maxCoeff() * kDeg, 0.05);
}

TYPED_TEST(RobustTyped, EstimatesGyroBiasDuringMotionToo) {
  // No rest at all: the bias comes only from the corrections.
  const Vec3d bias(0.5 * kRad, -0.4 * kRad, 0.3 * kRad);
  auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 200.0, 100.0, 0.005, 0.3);
  for (auto& ts : data) ts.sample.gyr += bias;
  // The motion estimate weighted in (the BROAD-tuned defaults weight it
  // little, README "Ablation").
  fusion::RobustParams on;
  on.bias_motion_noise = 0.2;
  on.bias_tau_lp = 1.0;
  fusion::RobustFilter<TypeParam> with_bias(on);
  fusion::RobustParams off;
  off.bias_at_rest = off.bias_in_motion = false;
  fusion::RobustFilter<TypeParam> without_bias(off);
  const auto a = run(with_bias, data, 100.0);
  const auto b = run(without_bias, data, 100.0);
  EXPECT_LT((with_bias.state().bias.template cast<double>() - bias).norm() * kDeg, 0.15);
  EXPECT_LT(a.rms_after, 0.5 * b.rms_after);
}

TEST(Robust, SixDModeIgnoresTheMagnetometer) {
  auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 30.0, 200.0);
  // A field that rotates by 90 degrees about the vertical halfway through:
  // a 9D filter must follow it, a 6D filter must not notice.
  for (auto& ts : data) {
    if (ts.sample.t_ns < 15'000'000'000) continue;
    const Vec3d turned(-testing::earth_field()[1], testing::earth_field()[0],
                       testing::earth_field()[2]);
    ts.sample.mag = math::rotate_inverse<double>(ts.q, turned);
  }
  fusion::RobustParams p6;
  p6.use_magnetometer = false;
  fusion::RobustFilter<double> f6(p6);
  const auto st = run(f6, data, 0.0);
  EXPECT_LT(st.max_after, 0.5);  // exact gyro: 6D keeps the heading it started with
  EXPECT_FALSE(f6.flags() & fusion::kFlagMagUsed);

  fusion::RobustParams p9;
  p9.mag_rejection = false;  // accept the turned field at once
  p9.tau_mag = 3.0;
  fusion::RobustFilter<double> f9(p9);
  run(f9, data, 0.0);
  const double h = heading_error_deg(f9.quaternion(), data.back().q);
  EXPECT_GT(std::abs(h), 45.0);  // the 9D heading followed the field
}

TEST(Robust, StartsFromTheFirstSampleIn6DWithZeroYaw) {
  const Quatd q0 = math::quat_normalized<double>(Quatd(0.8, 0.2, -0.1, 0.5));
  const auto data = testing::simulate(q0, wobble, 5.0, 100.0);
  fusion::RobustParams p;
  p.use_magnetometer = false;
  fusion::RobustFilter<double> f(p);
  f.update(data[0].sample);
  EXPECT_LT(inclination_error_deg(f.quaternion(), q0), 1e-5);
}

/// Heading error left at t = tau_mag after starting 20 degrees off, at rest,
/// at a given rate.
double heading_left_at_tau(const fusion::RobustParams& p, double rate) {
  const auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double) { return Vec3d::Zero(); }, 8.0, rate);
  fusion::RobustFilter<double> f(p);
  // Start with a heading 20 degrees off: the first sample's field turned.
  const double off = 20 * kRad;
  const Quatd turn(std::cos(off / 2), 0, 0, std::sin(off / 2));
  auto first = data[0].sample;
  first.mag = math::rotate_inverse<double>(turn, testing::earth_field());
  f.update(first);
  for (std::size_t i = 1; i < data.size(); ++i) {
    f.update(data[i].sample);
    if (static_cast<double>(data[i].sample.t_ns) * 1e-9 >= p.tau_mag)
      return std::abs(heading_error_deg(f.quaternion(), data[i].q)) / 20.0;
  }
  return -1;
}

/// The heading time constant means the same at any rate: the heading error
/// decays as exp(-t / tau_mag) at 100, 286 and 1000 Hz alike. With the bias
/// estimate on, the heading corrections also feed the bias (a faster, PI-like
/// response), still the same at every rate.
/// The per-step low-pass coefficient is 1 - exp(-dt / tau) for every step,
/// also when the step changes every sample (nanosecond-rounded timestamps,
/// a jittery clock) and across its series/library boundary.
TEST(Robust, LowPassCoefficientIsExactForEveryStep) {
  for (const double tau : {0.05, 0.5, 3.0, 30.0}) {
    fusion::detail::LowPassCoefficient<double> a(tau);
    for (const double dt0 : {1e-4, 1e-3, 3.5e-3, 0.01, 0.05, 0.2, 1.0}) {
      for (const double dt : {dt0, dt0 + 1e-9, dt0, dt0 * 1.3, dt0 - 1e-9, tau * 0.05}) {
        const double exact = -std::expm1(-dt / tau);
        EXPECT_NEAR(a(dt), exact, 1e-15 * exact) << "tau " << tau << " dt " << dt;
      }
    }
  }
}

/// The second-order Butterworth low-pass of the accelerometer holds its input
/// over each step (zero-order hold) and is discretised exactly, so its step
/// response at the sample times is the continuous one,
/// 1 - e^(-t/tau) (cos(t/tau) + sin(t/tau)), whatever the steps: steady,
/// alternating by a nanosecond, or jittering by 20 %.
TEST(Robust, ButterworthStepResponseIsTheContinuousOneAtAnySteps) {
  const double tau = 3.0;
  for (const int pattern : {0, 1, 2}) {
    fusion::detail::ButterworthLowPass<double> lp(tau);
    fusion::detail::ButterworthState<double> st;
    const Vec3d u(1.0, -2.0, 9.81);
    double t = 0, worst = 0;
    for (int i = 0; i < 20000; ++i) {
      double dt = 1e-3;
      if (pattern == 1) dt += (i % 2) * 1e-9;
      if (pattern == 2) dt *= 1.0 + 0.2 * std::sin(0.37 * i);
      lp.update(st, u, dt);
      t += dt;
      const double x = t / tau;
      const double y = 1.0 - std::exp(-x) * (std::cos(x) + std::sin(x));
      worst = std::max(worst, (st.y - y * u).cwiseAbs().maxCoeff() / u.norm());
    }
    EXPECT_GT(t, 3 * tau);
    EXPECT_LT(worst, 1e-12) << "pattern " << pattern;
  }
}

TEST(Robust, TimeConstantsAreRateIndependent) {
  fusion::RobustParams p;
  p.tau_mag = 2.0;
  p.mag_rejection = false;
  p.bias_at_rest = p.bias_in_motion = false;
  for (const double rate : {100.0, 286.0, 1000.0})
    EXPECT_NEAR(heading_left_at_tau(p, rate), std::exp(-1.0), 0.02) << rate << " Hz";
  p.bias_at_rest = p.bias_in_motion = true;
  const double at_100 = heading_left_at_tau(p, 100.0);
  EXPECT_GT(at_100, 0.0);
  for (const double rate : {286.0, 1000.0})
    EXPECT_NEAR(heading_left_at_tau(p, rate), at_100, 0.01) << rate << " Hz";
}

/// The same motion with the same noise density at three rates: the same
/// parameters give the same accuracy and the same bias estimate.
TEST(Robust, OneParameterSetServesAllRates) {
  const Vec3d bias(0.3 * kRad, -0.2 * kRad, 0.25 * kRad);
  std::vector<double> rms, bias_err;
  for (const double rate : {100.0, 286.0, 1000.0}) {
    // Noise density fixed: per-sample sigma grows with sqrt(rate).
    const double gyr_sigma = 0.004 * kRad * std::sqrt(rate);
    auto data = testing::simulate(
        Quatd(1, 0, 0, 0), [](double t) { return rest_then_wobble(t, 5); }, 60.0, rate, gyr_sigma,
        0.3);
    for (auto& ts : data) ts.sample.gyr += bias;
    fusion::RobustFilter<double> f;
    rms.push_back(run(f, data, 5.0).rms_after);
    bias_err.push_back((f.state().bias - bias).norm() * kDeg);
  }
  for (std::size_t i = 0; i < rms.size(); ++i) {
    EXPECT_LT(rms[i], 1.0) << "rate #" << i;
    EXPECT_NEAR(rms[i], rms[0], 0.25) << "rate #" << i;
    EXPECT_LT(bias_err[i], 0.05) << "rate #" << i;
  }
}

/// A neodymium magnet passing the sensor (hard iron, 300 uT peak) for 4 s:
/// the samples are rejected with the norm as the reason, the heading rides on
/// the gyro, and the flags clear after the magnet has gone.
TEST(Robust, RejectsAHardIronDisturbanceAndRecovers) {
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) { return rest_then_wobble(t, 3); }, 40.0, 200.0, 0.002, 0.3);
  const double t0 = 15, t1 = 19;
  for (auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    if (t < t0 || t > t1) continue;
    // Field of a magnet approaching and leaving, fixed in the room.
    const double s = std::sin(M_PI * (t - t0) / (t1 - t0));
    ts.sample.mag += math::rotate_inverse<double>(ts.q, Vec3d(300.0 * s * s * s, 50.0 * s, 0));
  }
  fusion::RobustFilter<double> f;
  fusion::RobustParams no_rejection;
  no_rejection.mag_rejection = false;
  no_rejection.mag_confidence_norm = 0.0;  // nor the soft down-weighting by the norm
  no_rejection.tau_mag = 1.0;
  fusion::RobustFilter<double> naive(no_rejection);
  bool rejected = false, norm_reason = false, used_during = false;
  double worst = 0, worst_naive = 0;
  for (const auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    f.update(ts.sample);
    naive.update(ts.sample);
    if (t > t0 + 0.5 && t < t1 - 0.5) {
      rejected |= (f.flags() & fusion::kFlagMagRejected) != 0;
      norm_reason |= (f.flags() & fusion::kFlagMagDisturbedNorm) != 0;
      used_during |= (f.flags() & fusion::kFlagMagUsed) != 0;
    }
    if (t > t0 && t < t1 + 5) {
      worst = std::max(worst, angle_deg(f.quaternion(), ts.q));
      worst_naive = std::max(worst_naive, angle_deg(naive.quaternion(), ts.q));
    }
  }
  EXPECT_TRUE(rejected);
  EXPECT_TRUE(norm_reason);
  EXPECT_FALSE(used_during);
  // Measured 1.27 degrees: with the default (BROAD-tuned) norm threshold of
  // 44 % the magnet's approach and departure still get through.
  EXPECT_LT(worst, 2.0);
  EXPECT_LT(worst, 0.2 * worst_naive);
  EXPECT_GT(worst_naive, 10.0);  // the disturbance is real
  // After the magnet: used again, no rejection, no reason bits.
  EXPECT_TRUE(f.flags() & fusion::kFlagMagUsed);
  EXPECT_FALSE(f.flags() & (fusion::kFlagMagRejected | fusion::kFlagMagDisturbedNorm |
                            fusion::kFlagMagDisturbedDip));
  EXPECT_FALSE(f.state().mag_disturbed);
}

/// A field that keeps its norm but changes its dip (a ferrous structure
/// bending the field) is rejected with the dip as the reason. (The
/// BROAD-tuned default dip threshold is wide, 60 degrees: on BROAD the norm
/// does the rejecting. A user who knows the local dip well sets it tighter,
/// as here.)
TEST(Robust, FlagsADipChangeWithItsReason) {
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) { return rest_then_wobble(t, 3); }, 20.0, 200.0);
  const Vec3d e = testing::earth_field();
  const double dip = std::atan2(-e[2], e[1]) - 25 * kRad;  // 25 degrees shallower
  const Vec3d bent(0, e.norm() * std::cos(dip), -e.norm() * std::sin(dip));
  bool dip_reason = false, norm_reason = false;
  fusion::RobustParams p;
  p.mag_dip_threshold_deg = 10.0;
  fusion::RobustFilter<double> f(p);
  for (auto& ts : data) {
    if (ts.sample.t_ns > 10'000'000'000) ts.sample.mag = math::rotate_inverse<double>(ts.q, bent);
    f.update(ts.sample);
    if (ts.sample.t_ns > 10'500'000'000) {
      dip_reason |= (f.flags() & fusion::kFlagMagDisturbedDip) != 0;
      norm_reason |= (f.flags() & fusion::kFlagMagDisturbedNorm) != 0;
    }
  }
  EXPECT_TRUE(dip_reason);
  EXPECT_FALSE(norm_reason);
}

/// A field that changes for good (a new room) is taken as the new reference
/// after mag_max_rejection_s.
TEST(Robust, AcceptsALastingNewFieldAfterTheTimeout) {
  fusion::RobustParams p;
  p.mag_max_rejection_s = 5.0;
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) { return rest_then_wobble(t, 3); }, 30.0, 100.0);
  fusion::RobustFilter<double> f(p);
  bool rejected_early = false;
  for (auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    if (t > 8) ts.sample.mag *= 1.6;  // 60 % stronger, same direction
    f.update(ts.sample);
    if (t > 9 && t < 12) rejected_early |= (f.flags() & fusion::kFlagMagRejected) != 0;
  }
  EXPECT_TRUE(rejected_early);
  EXPECT_TRUE(f.flags() & fusion::kFlagMagUsed);
  EXPECT_NEAR(f.state().mag_ref_norm, 1.6 * testing::earth_field().norm(), 2.0);
}

TEST(Robust, HeadingResetTakesTheNextMagnetometerSampleFully) {
  fusion::RobustParams p;
  p.mag_rejection = false;
  const auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 10.0, 100.0);
  fusion::RobustFilter<double> f(p);
  for (std::size_t i = 0; i < 500; ++i) f.update(data[i].sample);
  // The field turns by 40 degrees: without a reset the heading creeps (tau_mag).
  const double off = 40 * kRad;
  const Quatd turn(std::cos(off / 2), 0, 0, std::sin(off / 2));
  auto s = data[500].sample;
  s.mag =
      math::rotate_inverse<double>(data[500].q, math::rotate<double>(turn, testing::earth_field()));
  fusion::RobustFilter<double> g = f;
  g.update(s);
  EXPECT_LT(std::abs(std::abs(heading_error_deg(g.quaternion(), data[500].q)) - 0), 2.0);
  f.reset_heading();
  f.update(s);
  EXPECT_NEAR(std::abs(heading_error_deg(f.quaternion(), data[500].q)), 40.0, 0.5);
}

/// Taps on the sensor while it turns slowly: once a second a 30 m/s^2 jolt
/// of 5 ms and the rebound (a tap moves the sensor, it does not launch it).
/// The inclination stays within a degree.
TEST(Robust, RidesThroughImpacts) {
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) -> Vec3d { return 0.3 * wobble(t); }, 30.0, 1000.0);
  for (auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    const double phase = std::fmod(t, 1.0);
    const Vec3d jolt(30.0, -10.0, 20.0);
    if (phase < 0.005)
      ts.sample.acc += jolt;
    else if (phase < 0.01)
      ts.sample.acc -= jolt;
  }
  fusion::RobustFilter<double> f;
  EXPECT_LT(run(f, data, 1.0).max_incl, 1.0);
}

/// A sustained body acceleration: 2 m/s^2 for 2 s and back to rest (a
/// sprint start and stop). Trusting the accelerometer tilts the estimate by
/// atan(2 / 9.81) = 11.5 degrees; the low-pass in the near-inertial frame
/// keeps well below that, and the error is gone soon after.
TEST(Robust, KeepsInclinationThroughASustainedAcceleration) {
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double t) -> Vec3d { return 0.5 * wobble(t); }, 25.0, 200.0);
  for (auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    const double a = t > 8 && t < 10 ? 2.0 : t >= 10 && t < 12 ? -2.0 : 0.0;
    ts.sample.acc += math::rotate_inverse<double>(ts.q, Vec3d(a, 0, 0));
  }
  fusion::RobustFilter<double> f;
  double worst = 0, late = 0;
  for (const auto& ts : data) {
    f.update(ts.sample);
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    const double e = inclination_error_deg(f.quaternion(), ts.q);
    worst = std::max(worst, e);
    if (t > 20) late = std::max(late, e);
  }
  EXPECT_LT(worst, 0.5 * 11.5);
  EXPECT_LT(late, 1.0);
}

/// A foot on a circular track: every 0.7 s stride it stands still for
/// 0.1 s; in between it turns and carries a centripetal 1.28 m/s^2 that
/// turns with the heading at 0.4 rad/s (3.2 m/s on an 8 m circle), which
/// the 3 s low-pass passes at 0.8: about 5 deg of lean. The stance-phase
/// gravity update levels on the stances, where the specific force is
/// gravity alone.
TYPED_TEST(RobustTyped, StanceUpdateLevelsAFootOnACircle) {
  const auto stance = [](double t) { return std::fmod(t, 0.7) < 0.1; };
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0),
      [&](double t) -> Vec3d {
        return stance(t) ? Vec3d::Zero() : Vec3d(2.0 * wobble(3.0 * t) + Vec3d(0, 0, 0.4));
      },
      30.0, 200.0, 0.002);
  for (auto& ts : data) {
    const double t = static_cast<double>(ts.sample.t_ns) * 1e-9;
    if (stance(t)) continue;
    const Vec3d c = 1.28 * Vec3d(-std::cos(0.4 * t), -std::sin(0.4 * t), 0);
    ts.sample.acc += math::rotate_inverse<double>(ts.q, c);
  }
  const auto inclination_rms = [&](fusion::RobustParams p) {
    fusion::RobustFilter<TypeParam> f(p);
    double sum = 0;
    std::size_t n = 0;
    for (const auto& ts : data) {
      f.update(cast_sample<TypeParam>(ts.sample));
      if (ts.sample.t_ns < 10'000'000'000) continue;
      const double e = inclination_error_deg(f.quaternion().template cast<double>(), ts.q);
      sum += e * e;
      ++n;
    }
    return std::sqrt(sum / static_cast<double>(n));
  };
  fusion::RobustParams on;
  on.stance_update = true;
  const double without = inclination_rms({}), with = inclination_rms(on);
  std::printf("foot on a circle: inclination RMSE %.2f deg, with the stance update %.2f deg\n",
              without, with);
  // Measured 5.24 and 1.05 deg (float and double alike).
  EXPECT_GT(without, 4.0);
  EXPECT_LT(with, 1.5);
}

TEST(Robust, BadSamplesDoNotReachTheState) {
  const auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 10.0, 100.0, 0.01, 0.3);
  fusion::RobustFilter<double> clean, dirty;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t i = 0; i < data.size(); ++i) {
    clean.update(data[i].sample);
    if (i % 97 == 50) {
      auto bad = data[i].sample;
      bad.acc = Vec3d(nan, 0, 0);
      bad.mag = Vec3d(1e9, 0, 0);
      dirty.update(bad);
      EXPECT_TRUE(dirty.flags() & fusion::kFlagBadAcc);
      EXPECT_TRUE(dirty.flags() & fusion::kFlagBadMag);
      EXPECT_TRUE(dirty.quaternion().allFinite());
    } else {
      dirty.update(data[i].sample);
    }
  }
  EXPECT_LT(angle_deg(dirty.quaternion(), clean.quaternion()), 0.5);
}

TEST(Robust, ParamsAreStrictAndRoundTrip) {
  EXPECT_EQ(fusion::to_json(fusion::robust_params_from_json(fusion::default_params("robust"))),
            fusion::default_params("robust"));
  try {
    (void)fusion::make_filter<double>("robust", {{"tau_accc", 1.0}});
    FAIL() << "no error";
  } catch (const fusion::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("robust: unknown field 'tau_accc'"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW((void)fusion::make_filter<double>("robust", {{"tau_mag", -1.0}}),
               fusion::ParamError);
}

}  // namespace
}  // namespace fusion_robust_test
}  // namespace mimu

namespace mimu {
namespace fusion_robust_test {
namespace {

/// Collects the names a filter reports through the uniform introspection.
class NameCollector final : public fusion::StateVisitor<double> {
 public:
  void scalar(const char* name, double v) override { add(name, std::isfinite(v)); }
  void vector(const char* name, const Vec3d& v) override { add(name, v.allFinite()); }
  void flag(const char* name, bool) override { add(name, true); }
  void matrix(const char* name, const double* d, int rows, int cols) override {
    bool finite = rows > 0 && cols > 0;
    for (int i = 0; i < rows * cols; ++i) finite = finite && std::isfinite(d[i]);
    add(name, finite);
  }
  void label(const char* name, const char* v) override { add(name, v != nullptr && *v != '\0'); }
  std::vector<std::string> names;
  bool all_finite = true;

 private:
  void add(const char* name, bool ok) {
    names.emplace_back(name);
    all_finite = all_finite && ok;
  }
};

bool has(const std::vector<std::string>& v, const char* name) {
  return std::find(v.begin(), v.end(), name) != v.end();
}

/// state() / set_state() restore a run exactly: a second filter given the
/// first one's state halfway continues bit for bit as the first does.
template <typename Filter>
void expect_state_restores_run(const std::vector<TruthSample>& data) {
  Filter a, b;
  const std::size_t half = data.size() / 2;
  for (std::size_t i = 0; i < half; ++i) a.update(data[i].sample);
  b.set_state(a.state());
  for (std::size_t i = half; i < data.size(); ++i) {
    a.update(data[i].sample);
    b.update(data[i].sample);
    ASSERT_EQ(a.quaternion(), b.quaternion()) << "sample " << i;
    ASSERT_EQ(a.flags(), b.flags()) << "sample " << i;
  }
}

TEST(FilterState, SetStateContinuesARunExactly) {
  const auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 8.0, 200.0);
  expect_state_restores_run<fusion::RobustFilter<double>>(data);
  expect_state_restores_run<fusion::Ekf2<double>>(data);
  expect_state_restores_run<fusion::Ekf1<double>>(data);
  expect_state_restores_run<fusion::Madgwick<double>>(data);
  expect_state_restores_run<fusion::Mahony<double>>(data);
}

TEST(FilterState, EveryFilterReportsItsInternalStatesThroughTheInterface) {
  const auto data = testing::simulate(Quatd(1, 0, 0, 0), wobble, 3.0, 200.0);
  for (const std::string& name : fusion::filter_names()) {
    auto f = fusion::make_filter<double>(name);
    for (const auto& d : data) f->update(d.sample);
    NameCollector c;
    f->visit_internal_states(c);
    EXPECT_TRUE(c.all_finite) << name;
    if (name == "robust") {
      EXPECT_TRUE(has(c.names, "bias") && has(c.names, "mag_ref_norm") && has(c.names, "rest"));
    } else if (name == "ekf1" || name == "ekf2") {
      EXPECT_TRUE(has(c.names, "covariance") && has(c.names, "mag_model"));
    } else if (name == "mahony") {
      EXPECT_TRUE(has(c.names, "integral_feedback"));
    } else {
      EXPECT_TRUE(c.names.empty()) << name;
    }
  }
}

/// A run seeded with what another run learned starts with its bias and field
/// reference, the bias turned round for a time-reversed run.
TEST(FilterState, SeedCarriesBiasAndFieldReferenceAcrossRuns) {
  const Vec3d bias(0.01, -0.02, 0.015);
  auto data = testing::simulate(
      Quatd(1, 0, 0, 0), [](double) { return Vec3d::Zero(); }, 6.0, 200.0);
  for (auto& d : data) d.sample.gyr += bias;
  auto first = fusion::make_filter<double>("robust");
  for (const auto& d : data) first->update(d.sample);
  const fusion::LearnedState<double> learned = first->learned_state();
  ASSERT_TRUE(learned.has_bias && learned.has_mag_reference);
  EXPECT_LT((learned.bias - bias).norm(), 0.3 * bias.norm());

  fusion::RobustFilter<double> second;
  second.seed(learned, true);
  EXPECT_EQ(second.state().bias, Vec3d(-learned.bias));
  EXPECT_EQ(second.state().mag_ref_norm, learned.mag_ref_norm);
  EXPECT_TRUE(second.state().mag_ref_valid);
  // A filter that learns nothing has nothing to give and ignores a seed.
  auto madgwick = fusion::make_filter<double>("madgwick");
  EXPECT_FALSE(madgwick->learned_state().has_bias);
  madgwick->seed(learned, false);
  EXPECT_FALSE(madgwick->initialised());
}

}  // namespace
}  // namespace fusion_robust_test
}  // namespace mimu
