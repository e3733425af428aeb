// The paper's EKFs on exact synthetic motion: Jacobians, convergence,
// tracking, bad-input handling, float and double.
#include <gtest/gtest.h>

#include <cmath>

#include "mimu/fusion/paper_ekf.hpp"
#include "mimu/fusion/registry.hpp"
#include "test_motion.hpp"

namespace mimu {
namespace {

using testing::Quatd;
using testing::Vec3d;

constexpr double kDeg = 180.0 / M_PI;

Vec3d wobble(double t) {
  return Vec3d(0.8 * std::sin(1.3 * t), 0.6 * std::cos(0.7 * t), 0.9 * std::sin(0.5 * t + 1.0));
}

template <typename Filter>
double max_error_deg(Filter& f, const std::vector<testing::TruthSample>& data, std::size_t skip) {
  double worst = 0;
  for (std::size_t i = 0; i < data.size(); ++i) {
    f.update(data[i].sample);
    if (i >= skip)
      worst = std::max(worst, math::quat_angle_between<double>(f.quaternion(), data[i].q) * kDeg);
  }
  return worst;
}

TEST(Ekf2, TracksExactMotionWithStrongMagnetometerTrust) {
  fusion::Ekf2Params p;
  p.rm_residual = {1e-4, 0.0, 0.0};
  p.rm_inclination = {1e-4, 0.0, 0.0};
  fusion::Ekf2<double> f(p);
  const auto data = testing::simulate(math::identity_quat<double>(), wobble, 60.0, 200.0);
  EXPECT_LT(max_error_deg(f, data, 0), 0.5);
}

TEST(Ekf2, TracksExactMotionWithDefaults) {
  fusion::Ekf2<double> f;
  const auto data = testing::simulate(math::identity_quat<double>(), wobble, 60.0, 200.0);
  EXPECT_LT(max_error_deg(f, data, 0), 0.5);
}

TEST(Ekf1, TracksExactMotion) {
  fusion::Ekf1<double> f;
  const auto data = testing::simulate(math::identity_quat<double>(), wobble, 60.0, 200.0);
  EXPECT_LT(max_error_deg(f, data, 0), 0.5);
}

}  // namespace
}  // namespace mimu

namespace mimu {
namespace {
TEST(Ekf2Probe, BiasAndNoise) {
  for (double v : {1e-4, 1e-3, 1e-2, 1e-1}) {
    fusion::Ekf2Params p;
    p.rm_residual = {v, 0.0, 0.0};
    p.rm_inclination = {v, 0.0, 0.0};
    fusion::Ekf2<double> f(p);
    auto data = testing::simulate(math::identity_quat<double>(), wobble, 120.0, 286.0, 0.003, 0.3);
    for (auto& d : data) d.sample.gyr += Vec3d(0, 0, 0.005);
    double worst = 0, sum = 0;
    for (std::size_t i = 0; i < data.size(); ++i) {
      f.update(data[i].sample);
      double e = math::quat_angle_between<double>(f.quaternion(), data[i].q) * kDeg;
      worst = std::max(worst, e);
      sum += e * e;
    }
    std::printf("v=%g max %.3f rms %.3f\n", v, worst, std::sqrt(sum / data.size()));
  }
}
}  // namespace
}  // namespace mimu
