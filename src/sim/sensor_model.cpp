#include "mimu/sim/sensor_model.hpp"
#include "mimu/math/units.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace mimu::sim {
namespace {
constexpr double kHour = 3600.0;

// The datasheets give tolerances as limits; we read them as 3 sigma.
constexpr double kLimitToSigma = 1.0 / 3.0;

SensorModel mpu9150() {
  SensorModel m;
  m.name = "MPU-9150";
  // Gyro: MPU-9150 product specification (0.005 dps/sqrt(Hz) rate noise,
  // +-2000 dps at 16.4 LSB/dps, sensitivity tolerance +-3 %, cross-axis +-2 %,
  // initial ZRO tolerance +-20 dps). Bias instability and random walk are not
  // in the datasheet: typical of this class of MEMS gyro (assumed).
  m.gyr.noise_density = 0.005 * math::kRadPerDeg;
  m.gyr.bias_instability = 20.0 * math::kRadPerDeg / kHour;
  m.gyr.random_walk = 2e-4 * math::kRadPerDeg;
  m.gyr.range = 2000.0 * math::kRadPerDeg;
  m.gyr.lsb = math::kRadPerDeg / 16.4;
  m.gyr.scale_sigma = 0.03 * kLimitToSigma;
  m.gyr.cross_axis_sigma = 0.02 * kLimitToSigma;
  m.gyr.bias_sigma = 20.0 * math::kRadPerDeg * kLimitToSigma;
  // Accelerometer: 400 ug/sqrt(Hz), +-16 g at 2048 LSB/g, +-3 % sensitivity,
  // +-2 % cross-axis, zero-g offset +-80 mg (X, Y). Instability and random
  // walk assumed.
  m.acc.noise_density = 400e-6 * math::kStandardGravity;
  m.acc.bias_instability = 60e-6 * math::kStandardGravity;
  m.acc.random_walk = 1e-5;
  m.acc.range = 16.0 * math::kStandardGravity;
  m.acc.lsb = math::kStandardGravity / 2048.0;
  m.acc.scale_sigma = 0.03 * kLimitToSigma;
  m.acc.cross_axis_sigma = 0.02 * kLimitToSigma;
  m.acc.bias_sigma = 80e-3 * math::kStandardGravity * kLimitToSigma;
  // AK8975: 0.3 uT/LSB, 13 bit (+-4095 LSB, +-1229 uT). Noise (about 0.6 uT
  // rms at 100 Hz), sensitivity spread, soft and hard iron of the board are
  // assumed.
  m.mag.noise_density = 0.06;
  m.mag.range = 4095 * 0.3;
  m.mag.lsb = 0.3;
  m.mag.scale_sigma = 0.05 * kLimitToSigma;
  m.mag.cross_axis_sigma = 0.03 * kLimitToSigma;
  m.mag.bias_sigma = 5.0;
  return m;
}

SensorModel icm20602() {
  SensorModel m;
  m.name = "ICM-20602+MMC3416";
  // ICM-20602 datasheet: gyro noise 0.004 dps/sqrt(Hz), sensitivity error
  // +-1 %, +-2000 dps at 16.4 LSB/dps; accel noise 100 ug/sqrt(Hz), +-16 g at
  // 2048 LSB/g. ZRO (+-1 dps), zero-g offset (+-25 mg), cross-axis (+-2 %),
  // bias instability and random walk: typical values (assumed), better than
  // the MPU-9150's as the paper's Figure 3 shows.
  m.gyr.noise_density = 0.004 * math::kRadPerDeg;
  m.gyr.bias_instability = 5.0 * math::kRadPerDeg / kHour;
  m.gyr.random_walk = 5e-5 * math::kRadPerDeg;
  m.gyr.range = 2000.0 * math::kRadPerDeg;
  m.gyr.lsb = math::kRadPerDeg / 16.4;
  m.gyr.scale_sigma = 0.01 * kLimitToSigma;
  m.gyr.cross_axis_sigma = 0.02 * kLimitToSigma;
  m.gyr.bias_sigma = 1.0 * math::kRadPerDeg * kLimitToSigma;
  m.acc.noise_density = 100e-6 * math::kStandardGravity;
  m.acc.bias_instability = 20e-6 * math::kStandardGravity;
  m.acc.random_walk = 4e-6;
  m.acc.range = 16.0 * math::kStandardGravity;
  m.acc.lsb = math::kStandardGravity / 2048.0;
  m.acc.scale_sigma = 0.01 * kLimitToSigma;
  m.acc.cross_axis_sigma = 0.02 * kLimitToSigma;
  m.acc.bias_sigma = 25e-3 * math::kStandardGravity * kLimitToSigma;
  // MMC3416xPJ: +-16 G, 16 bit (2048 counts/G: 0.0488 uT/LSB), about 0.15 uT
  // rms at 500 Hz (assumed from its total rms noise figure).
  m.mag.noise_density = 0.0067;
  m.mag.range = 1600.0;
  m.mag.lsb = 100.0 / 2048.0;
  m.mag.scale_sigma = 0.05 * kLimitToSigma;
  m.mag.cross_axis_sigma = 0.03 * kLimitToSigma;
  m.mag.bias_sigma = 5.0;
  return m;
}

}  // namespace

std::optional<SensorModel> sensor_preset(const std::string& name) {
  if (name == "mpu9150") return mpu9150();
  if (name == "icm20602") return icm20602();
  return std::nullopt;
}

std::vector<std::string> sensor_preset_names() {
  return {"mpu9150", "icm20602"};
}

SensorModel without_deterministic_errors(SensorModel m) {
  for (TriadModel* t : {&m.gyr, &m.acc, &m.mag}) {
    t->S = Eigen::Matrix3d::Identity();
    t->b = Eigen::Vector3d::Zero();
  }
  return m;
}

TriadErrors draw_errors(const TriadModel& m, Rng& rng) {
  TriadErrors e;
  // Draw every number even when a fixed value replaces it, so that fixing S
  // of one sensor does not shift the random stream of the others.
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      s(r, c) += rng.normal() * (r == c ? m.scale_sigma : m.cross_axis_sigma);
  Eigen::Vector3d b;
  for (int i = 0; i < 3; ++i) b[i] = rng.normal() * m.bias_sigma;
  e.S = m.S ? *m.S : s;
  e.b = m.b ? *m.b : b;
  return e;
}

double gauss_markov_adev(double tau, double corr_time) {
  // AVAR of a first-order Gauss-Markov process with unit stationary variance
  // and correlation time T: (2T/tau) [1 - T/(2 tau) (3 - 4 e^-x + e^-2x)],
  // x = tau / T. For small x use the series (the bracket cancels badly).
  const double x = tau / corr_time;
  double avar;
  if (x < 1e-3) {
    avar = 2.0 * x / 3.0 - x * x / 4.0;  // leading terms: random-walk-like
  } else {
    avar = (2.0 / x) * (1.0 - (3.0 - 4.0 * std::exp(-x) + std::exp(-2.0 * x)) / (2.0 * x));
  }
  return std::sqrt(std::max(0.0, avar));
}

TriadNoise::TriadNoise(const TriadModel& m, double rate_hz, std::uint64_t seed,
                       std::uint64_t stream)
    : rng_(seed, stream) {
  const double dt = 1.0 / rate_hz;
  white_sigma_ = m.noise_density * std::sqrt(rate_hz);
  rw_sigma_ = m.random_walk * std::sqrt(dt);
  if (m.bias_instability > 0 && m.flicker_tau_max_s > m.flicker_tau_min_s) {
    // Two processes per decade give an ADEV floor flat to a fraction of a
    // percent between about 5 tau_min and tau_max / 5.
    std::vector<double> taus;
    for (double t = m.flicker_tau_min_s; t <= m.flicker_tau_max_s * 1.0001; t *= std::sqrt(10.0))
      taus.push_back(t);
    const double mid = std::sqrt(m.flicker_tau_min_s * m.flicker_tau_max_s);
    double avar_unit = 0.0;
    for (double t : taus) avar_unit += std::pow(gauss_markov_adev(mid, t), 2);
    // 0.664 B is the floor of flicker noise of bias instability B (IEEE 952).
    const double sigma_b = 0.664 * m.bias_instability / std::sqrt(avar_unit);
    for (double t : taus) {
      const double phi = std::exp(-dt / t);
      phi_.push_back(phi);
      drive_.push_back(sigma_b * std::sqrt(1.0 - phi * phi));
      // Start in the stationary distribution, so the log is stationary from
      // its first sample.
      gm_.emplace_back(sigma_b * rng_.normal(), sigma_b * rng_.normal(), sigma_b * rng_.normal());
    }
  }
}

Eigen::Vector3d TriadNoise::next() {
  Eigen::Vector3d drift = rw_;
  for (std::size_t j = 0; j < gm_.size(); ++j) drift += gm_[j];
  drift_ = drift;
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) out[i] = drift[i] + white_sigma_ * rng_.normal();
  // Advance the states to the next sample.
  for (std::size_t j = 0; j < gm_.size(); ++j)
    for (int i = 0; i < 3; ++i) gm_[j][i] = phi_[j] * gm_[j][i] + drive_[j] * rng_.normal();
  if (rw_sigma_ > 0)
    for (int i = 0; i < 3; ++i) rw_[i] += rw_sigma_ * rng_.normal();
  return out;
}

Eigen::Vector3d digitise(const Eigen::Vector3d& v, const TriadModel& m) {
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) {
    double x = std::clamp(v[i], -m.range, m.range);
    if (m.lsb > 0) {
      // Whole counts, and the count range of a signed converter: the top
      // count can lie just inside the range.
      const double max_count = std::floor(m.range / m.lsb);
      x = std::clamp(std::nearbyint(x / m.lsb), -max_count, max_count) * m.lsb;
    }
    out[i] = x;
  }
  return out;
}

}  // namespace mimu::sim
