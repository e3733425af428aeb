#include "mimu/calib/allan_report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace mimu::calib {
namespace {

TriadAllan triad(std::span<const Eigen::Vector3d> v, double rate_hz, const AllanOptions& opt,
                 const char* what) {
  TriadAllan t;
  std::vector<double> y(v.size());
  for (int a = 0; a < 3; ++a) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      y[i] = v[i][a];
      if (!std::isfinite(y[i]))
        throw std::invalid_argument(fmt::format("allan: {} row {} is not finite", what, i));
    }
    t.curves[static_cast<std::size_t>(a)] = allan_deviation(y, rate_hz, opt);
    t.fits[static_cast<std::size_t>(a)] = fit_noise(t.curves[static_cast<std::size_t>(a)]);
  }
  return t;
}

double worst(const TriadAllan& t, double NoiseFit::*field) {
  double m = 0;
  for (const auto& f : t.fits) m = std::max(m, f.*field);
  return m;
}

}  // namespace

AllanReport allan_report(std::span<const Eigen::Vector3d> gyr, std::span<const Eigen::Vector3d> acc,
                         double rate_hz, const std::string& name, const AllanOptions& opt) {
  if (gyr.size() < 100 || acc.size() != gyr.size())
    throw std::invalid_argument(fmt::format(
        "allan: need at least 100 gyroscope and accelerometer samples of equal count ({} and {})",
        gyr.size(), acc.size()));
  AllanReport r;
  r.name = name;
  r.rate_hz = rate_hz;
  r.samples = gyr.size();
  r.gyr = triad(gyr, rate_hz, opt, "gyroscope");
  r.acc = triad(acc, rate_hz, opt, "accelerometer");
  return r;
}

std::string kalibr_imu_yaml(const AllanReport& r, const std::string& topic) {
  // Kalibr's units: noise density unit/sqrt(Hz) (= our N), random walk
  // unit/s/sqrt(Hz) (= our K, unit/sqrt(s) per second).
  return fmt::format(
      "# Kalibr IMU noise model from the Allan deviation of {} ({} samples at {:g} Hz),\n"
      "# written by mimu allan; per sensor the largest of the three axes.\n"
      "# Bias instability (not a Kalibr field): gyroscope {:.6e} rad/s, accelerometer {:.6e} "
      "m/s^2.\n"
      "rostopic: {}\n"
      "update_rate: {:g}\n"
      "accelerometer_noise_density: {:.6e}   # m/s^2/sqrt(Hz)\n"
      "accelerometer_random_walk: {:.6e}     # m/s^3/sqrt(Hz)\n"
      "gyroscope_noise_density: {:.6e}       # rad/s/sqrt(Hz)\n"
      "gyroscope_random_walk: {:.6e}         # rad/s^2/sqrt(Hz)\n",
      r.name, r.samples, r.rate_hz, worst(r.gyr, &NoiseFit::bias_instability),
      worst(r.acc, &NoiseFit::bias_instability), topic, r.rate_hz,
      worst(r.acc, &NoiseFit::noise_density), worst(r.acc, &NoiseFit::random_walk),
      worst(r.gyr, &NoiseFit::noise_density), worst(r.gyr, &NoiseFit::random_walk));
}

nlohmann::json allan_json(const AllanReport& r) {
  auto triad_json = [](const TriadAllan& t, const char* unit) {
    nlohmann::json axes = nlohmann::json::array();
    const char* names[3] = {"x", "y", "z"};
    for (std::size_t a = 0; a < 3; ++a) {
      const NoiseFit& f = t.fits[a];
      axes.push_back({{"axis", names[a]},
                      {fmt::format("noise_density_{}_per_sqrt_hz", unit), f.noise_density},
                      {fmt::format("bias_instability_{}", unit), f.bias_instability},
                      {fmt::format("random_walk_{}_per_sqrt_s", unit), f.random_walk},
                      {"min_adev", f.min_adev},
                      {"min_tau_s", f.min_tau_s},
                      {"tau_s", t.curves[a].tau_s},
                      {"adev", t.curves[a].adev}});
    }
    return axes;
  };
  return {{"name", r.name},
          {"rate_hz", r.rate_hz},
          {"samples", r.samples},
          {"gyr", triad_json(r.gyr, "rad_s")},
          {"acc", triad_json(r.acc, "m_s2")}};
}

}  // namespace mimu::calib
