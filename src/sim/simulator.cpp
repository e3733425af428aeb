#include "mimu/sim/simulator.hpp"

#include <fmt/format.h>

#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace mimu::sim {
namespace {

// dq/dt = 1/2 q (x) [0, w] for the body-frame rate w.
Quat qdot(const Quat& q, const Vec3& w) {
  return 0.5 * math::quat_multiply<double>(q, Quat(0, w[0], w[1], w[2]));
}

sensor::AxisCalibration axis_cal(const TriadErrors& e) {
  return sensor::AxisCalibration(e.S, e.b);
}

std::uint64_t node_seed(const SimOptions& opt, std::size_t index) {
  return mix_seed(opt.seed, 1000 + index);
}

const NodeMount& checked_node(const Scenario& sc, std::size_t index, const SimOptions& opt) {
  if (index >= sc.nodes.size())
    throw std::out_of_range(fmt::format("simulate_node: node {} of {}", index, sc.nodes.size()));
  if (!(opt.rate_hz > 0) || !(opt.mag_rate_hz > 0))
    throw std::invalid_argument("simulate_node: rates must be > 0");
  return sc.nodes[index];
}

}  // namespace

NodeStream::NodeStream(const Scenario& sc, std::size_t index, const SimOptions& opt, double start_s)
    : sc_(sc),
      node_(checked_node(sc, index, opt)),
      rate_hz_(opt.rate_hz),
      mag_rate_hz_(std::min(opt.mag_rate_hz, opt.rate_hz)),
      start_s_(start_s),
      dt_(1.0 / opt.rate_hz),
      h_(0),
      ng_(sc.sensor.gyr, opt.rate_hz, node_seed(opt, index), 2),
      na_(sc.sensor.acc, opt.rate_hz, node_seed(opt, index), 3),
      nm_(sc.sensor.mag, std::min(opt.mag_rate_hz, opt.rate_hz), node_seed(opt, index), 4) {
  const SensorModel& model = sc.sensor;
  Rng cal_rng(node_seed(opt, index), 1);
  eg_ = draw_errors(model.gyr, cal_rng);
  ea_ = draw_errors(model.acc, cal_rng);
  em_ = draw_errors(model.mag, cal_rng);
  cal_.node_id = static_cast<std::uint32_t>(index + 1);
  cal_.sensor_model = model.name;
  cal_.date = "simulated";
  cal_.gyr = axis_cal(eg_);
  cal_.acc = axis_cal(ea_);
  cal_.mag = axis_cal(em_);
  substeps_ = std::max(1, static_cast<int>(std::ceil(opt.internal_rate_hz / opt.rate_hz - 1e-9)));
  h_ = dt_ / substeps_;
  win_ = {state_at(-1), state_at(0), state_at(1), state_at(2)};
  q_ = win_[1].q;
}

NodeStream::SensorState NodeStream::state_at(std::int64_t j) const {
  // The body's state carried through the mount.
  const RotState body = node_.body->rotation(start_s_ + static_cast<double>(j) * h_);
  const RotState s = compose(body, fixed_rotation(node_.mount));
  return {s.q, s.w};
}

Vec3 NodeStream::position(double t) {
  const std::int64_t key = std::llround(t * 1e9);
  for (const Memo& e : memo_)
    if (e.used && e.t_ns == key) return e.p;
  RotState body;
  Vec3 p;
  node_.body->pose(t, body, p);
  Memo& e = memo_[memo_next_];
  memo_next_ = (memo_next_ + 1) % memo_.size();
  e = Memo{true, key, Vec3(p + math::rotate<double>(body.q, node_.lever))};
  return e.p;
}

Vec3 NodeStream::acceleration(double t) {
  // Second derivative by the 5-point central difference: O(h^4)
  // truncation; at h = 1 ms both truncation and rounding stay far below a
  // micro-g.
  constexpr double h = 1e-3;
  const Vec3 p0 = position(t);
  const Vec3 p1 = position(t + h), m1 = position(t - h);
  const Vec3 p2 = position(t + 2 * h), m2 = position(t - 2 * h);
  return (-p2 + 16.0 * p1 - 30.0 * p0 + 16.0 * m1 - m2) / (12.0 * h * h);
}

const NodeStream::Sample& NodeStream::next() {
  const std::size_t k = k_++;
  const double t = start_s_ + static_cast<double>(k) * dt_;
  if (k > 0) {
    // RK4 over the substeps from the previous sample: the truth
    // orientation comes from integrating the truth rate, so the two agree
    // by construction (to the integrator's error, which the sample
    // reports). The midpoint rates come from the cubic through the four
    // nearest grid rates (4th order, like RK4 itself), so each substep
    // costs one rate evaluation instead of two.
    const double h = h_;
    for (int s = 0; s < substeps_; ++s) {
      const Vec3& w_a = win_[1].w;
      const Vec3& w_b = win_[2].w;
      const Vec3 w_m = (9.0 * (win_[1].w + win_[2].w) - win_[0].w - win_[3].w) / 16.0;
      const Quat k1 = qdot(q_, w_a);
      const Quat k2 = qdot(q_ + 0.5 * h * k1, w_m);
      const Quat k3 = qdot(q_ + 0.5 * h * k2, w_m);
      const Quat k4 = qdot(q_ + h * k3, w_b);
      q_ = math::quat_normalized<double>(q_ + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
      ++grid_;
      win_ = {win_[1], win_[2], win_[3], state_at(grid_ + 2)};
    }
  }
  const SensorState& st = win_[1];  // at start_s + grid * h, i.e. t
  if (q_.dot(st.q) < 0) q_ = -q_;   // same hemisphere as the analytic one, for the output
  const SensorModel& model = sc_.sensor;
  Sample& out = s_;
  out.t = t;
  out.integration_error_rad = math::quat_angle_between<double>(q_, st.q);
  const Vec3 pos = position(t);
  const Vec3 f = math::rotate_inverse<double>(q_, Vec3(acceleration(t) + sc_.env.gravity_up()));
  const Vec3 m = math::rotate_inverse<double>(q_, sc_.env.field(pos, t));
  out.quat = q_;
  out.movement = t >= sc_.movement_from_s;
  out.truth_gyr = st.w;
  out.truth_acc = f;
  out.truth_mag = m;
  out.truth_pos = pos;

  // Eq. 1 and 2: raw = S x + b + noise, then the converter.
  const Vec3 g_noise = ng_.next();
  out.truth_gyr_bias = eg_.b + ng_.drift();
  out.gyr = digitise(eg_.S * st.w + eg_.b + g_noise, model.gyr);
  out.acc = digitise(ea_.S * f + ea_.b + na_.next(), model.acc);
  // The magnetometer samples at its own rate: a row gets a reading when a
  // magnetometer sample time falls in (t_{k-1}, t_k]; other rows are NaN.
  const auto count = static_cast<std::int64_t>(
      std::floor(static_cast<double>(k) * mag_rate_hz_ / rate_hz_ + 1e-9));
  if (count > mag_count_) {
    mag_count_ = count;
    out.mag = digitise(em_.S * m + em_.b + nm_.next(), model.mag);  // Eq. 3
  } else {
    out.mag = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  return out;
}

std::size_t sample_count(const Scenario& sc, const SimOptions& opt) {
  return static_cast<std::size_t>(std::floor(sc.duration_s * opt.rate_hz + 1e-9));
}

NodeOutput simulate_node(const Scenario& sc, std::size_t index, const SimOptions& opt,
                         const Progress& progress) {
  NodeStream stream(sc, index, opt);
  const NodeMount& node = sc.nodes[index];
  const SensorModel& model = sc.sensor;

  NodeOutput out;
  out.name = node.name;
  if (sc.record_mounts) out.truth_mount = node.mount;
  out.calibration = stream.calibration();
  const double mag_rate = std::min(opt.mag_rate_hz, opt.rate_hz);

  const std::size_t n = sample_count(sc, opt);
  if (n == 0) throw std::invalid_argument("simulate_node: duration gives no sample");
  NodeOutput& rec = out;
  out.scenario = sc.name;
  out.sensor_model = model.name;
  out.rate_hz = opt.rate_hz;
  out.mag_rate_hz = mag_rate;
  out.seed = opt.seed;
  rec.time_ns.resize(n);
  rec.gyr.resize(n);
  rec.acc.resize(n);
  rec.mag.resize(n);
  rec.quat.resize(n);
  rec.movement.resize(n);
  out.truth_gyr.resize(n);
  out.truth_acc.resize(n);
  out.truth_mag.resize(n);
  out.truth_pos.resize(n);
  out.truth_gyr_bias.resize(n);
  const std::size_t report_every = std::max<std::size_t>(1, n / 100);

  for (std::size_t k = 0; k < n; ++k) {
    const NodeStream::Sample& s = stream.next();
    out.max_integration_error_rad =
        std::max(out.max_integration_error_rad, s.integration_error_rad);
    rec.time_ns[k] = std::llround(static_cast<double>(k) * 1e9 / opt.rate_hz);
    rec.quat[k] = s.quat;
    rec.movement[k] = s.movement ? 1 : 0;
    out.truth_gyr[k] = s.truth_gyr;
    out.truth_acc[k] = s.truth_acc;
    out.truth_mag[k] = s.truth_mag;
    out.truth_pos[k] = s.truth_pos;
    out.truth_gyr_bias[k] = s.truth_gyr_bias;
    rec.gyr[k] = s.gyr;
    rec.acc[k] = s.acc;
    rec.mag[k] = s.mag;
    if (progress && (k % report_every == 0 || k + 1 == n))
      progress(static_cast<double>(k + 1) / static_cast<double>(n));
  }
  out.info = fmt::format(
      "mimu simulate: scenario {}, node {} ({} of {}), sensor {}, {} Hz (magnetometer {} Hz), "
      "seed {}; opt_quat is the true orientation; raw readings, calibrate with calib_* or the "
      "calibration JSON",
      sc.name, node.name, index + 1, sc.nodes.size(), model.name, opt.rate_hz, mag_rate, opt.seed);
  return out;
}

}  // namespace mimu::sim
