// The robust filter: a VQF-style orientation filter.
//
// It follows the design of VQF: D. Laidig and T. Seel, "VQF: Highly accurate
// IMU orientation estimation with bias estimation and magnetic disturbance
// rejection", Information Fusion 91 (2023) 187-204,
// doi:10.1016/j.inffus.2022.10.014. As in VQF, the orientation is split into
// three factors, each corrected by one sensor only:
//
//     q = q_heading(delta) (x) q_inclination (x) q_gyro
//
//   q_gyro         strapdown integration of the bias-corrected gyro: sensor ->
//                  G, a frame that is almost inertial because it drifts only
//                  with the residual gyro bias.
//   q_inclination  G -> I, turned only about horizontal axes so that the
//                  low-passed specific force, expressed in G, points up. Body
//                  acceleration averages out in a near-inertial frame (its
//                  integral is a velocity change), gravity does not: the
//                  low-pass removes acceleration without the lag a low-pass
//                  of the sensor-frame accelerometer has during rotation. The
//                  low-pass is a second-order Butterworth whose mean delay is
//                  tau_acc, as in VQF.
//   q_heading      I -> ENU, a rotation about the vertical only, so the
//                  magnetometer can never tilt the inclination. The heading
//                  offset follows the magnetometer's azimuth with a time
//                  constant, unless the field is judged disturbed.
//
// Also from VQF: the rest detector (gyro and accelerometer close to their
// low-pass for a minimum time) feeding a gyro-bias Kalman filter; magnetic
// disturbance rejection from the field's norm and dip against a learned
// reference, with a new steady field accepted after a timeout; and several
// of VQF's defaults (tau_acc 3 s; rest 2 deg/s and 0.5 m/s^2 for 1.5 s with a
// 0.5 s low-pass; bias clip 2 deg/s; initial bias sigma 0.5 deg/s; 60 s
// maximum rejection).
//
// What mimu does differently (own code, not VQF's):
//   - q_inclination is recomputed from the low-passed specific force every
//     step as the shortest horizontal-axis rotation (no chain of small
//     corrections), so shaking cannot turn it about the vertical.
//   - The low-pass is discretised exactly (matrix exponential) for the
//     measured dt of every sample, and every other gain is a time constant
//     turned into a per-step coefficient from the measured dt: one parameter
//     set from 100 Hz to 1 kHz and over jittery timestamps.
//   - The in-motion bias measurement reads the bias off the low-passed
//     inclination and (optionally) heading corrections through the
//     low-passed rotation, as a 3-state Kalman update; its Kalman step runs
//     at a fixed ~100 Hz whatever the sample rate.
//   - Magnetic rejection: norm and dip thresholds as in VQF, an optional
//     heading-innovation check, an optional heading time constant that grows
//     smoothly with the field's deviation from the reference
//     (mag_confidence_*), the reference following accepted samples with its
//     own time constant, and per-sample reason flags.
//   - A start that waits (up to 0.5 s) for an accelerometer sample near 1 g,
//     and a seed_from() for offline backward passes.
//   - Defaults: heading time constant 10 s (VQF: 9 s) while the field's norm
//     matches the reference, growing as (1 + (dn / 3 %)^2); see README
//     "Accuracy" for the cross-validated figures.
//
// Around these:
//   - gyro bias: a 3-state Kalman filter in the sensor frame. At rest it
//     measures the low-passed gyro directly; in motion it reads the bias off
//     the corrections the accelerometer and magnetometer keep making (a
//     residual bias b makes the gyro frame drift at R b in the earth frame,
//     which the corrections cancel on average).
//   - magnetic reference: the field norm and dip learned while undisturbed.
//     A sample whose norm or dip is off the reference, or whose heading
//     innovation is implausibly large, is rejected, with the reason in the
//     flags; heading then rides on the bias-corrected gyro. A disturbance
//     that lasts (a new, steady field) is accepted as the new reference after
//     a timeout.
//   - every gain is a time constant: per-step coefficients are computed from
//     the measured time step, so one parameter set serves 100 Hz to 1 kHz.
//
// Embedded-class: no heap, no exceptions, float or double throughout.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/initial_orientation.hpp"
#include "mimu/math/units.hpp"

namespace mimu::fusion {

/// Parameters of the robust filter. All gains are time constants (seconds) or
/// noise densities, never per-sample values. Defaults (= config/robust_tuned.json):
/// VQF's where the design is VQF's; the rest are rounded outputs of `mimu tune`
/// on BROAD, whose held-out quality `mimu eval --cv trial` measures. The
/// in-motion bias estimate is weighted very little (bias_motion_noise 10):
/// BROAD's gyros come calibrated (README "Ablation").
struct RobustParams {
  bool use_magnetometer = true;  // false: 6D mode (heading from the gyro alone)
  double tau_acc = 3.0;          // s: low-pass of specific force in the gyro frame
  bool acc_butterworth = true;   // second-order Butterworth (false: two first-order stages)
  double tau_mag = 10.0;         // s: heading time constant while the field matches its reference
  double acc_reject = 0.0;       // m/s^2: | |a| - g | above this is an impact, not fed (0: off)

  // Gyro bias (Kalman filter, sensor frame).
  bool bias_at_rest = true;
  bool bias_in_motion = true;
  double bias_sigma_init_dps = 0.5;     // deg/s: prior standard deviation
  double bias_drift_dps = 0.01;         // deg/s per sqrt(s): random walk of the true bias
  double bias_motion_noise = 10.0;      // deg/s * sqrt(s): density of the motion measurement
  double bias_rest_noise = 0.02;        // deg/s * sqrt(s): density of the rest measurement
  double bias_tau_lp = 1.5;             // s: low-pass of the corrections read as bias
  bool bias_motion_heading = true;      // heading corrections count as a bias measurement too
  double bias_max_dps = 2.0;            // deg/s: |bias| is clamped to this
  double rest_gyr_threshold_dps = 2.0;  // deg/s: gyro deviation from its low-pass at rest
  double rest_acc_threshold = 0.5;      // m/s^2: accelerometer deviation from its low-pass
  double rest_tau_lp = 0.5;             // s: the low-pass the deviations are taken from
  double rest_min_duration_s = 1.5;     // s: this long below both thresholds is rest

  // Magnetic disturbance handling.
  bool mag_rejection = true;
  double mag_norm_threshold = 0.25;           // relative deviation of |m| from the reference
  double mag_dip_threshold_deg = 60.0;        // deg: dip deviation from the reference
  double mag_innovation_threshold_deg = 0.0;  // deg: heading innovation (0: off)
  double mag_ref_tau = 30.0;                  // s: the reference follows accepted samples
  double mag_ref_learn_s = 2.0;         // s: after the start, every sample teaches the reference
  double mag_min_undisturbed_s = 1.0;   // s: undisturbed this long before samples count
  double mag_max_rejection_s = 60.0;    // s: a steady new field is accepted after this
  double mag_new_field_tau = 3.0;       // s: low-pass of the candidate new field
  double mag_fast_tau = 1.0;            // s: heading time constant right after re-acceptance
  double mag_fast_duration_s = 0.0;     // s: how long the fast time constant is used (0: off)
  double mag_confidence_norm = 0.03;    // relative |m| deviation that doubles tau_mag (0: off)
  double mag_confidence_dip_deg = 0.0;  // deg: dip deviation that doubles tau_mag (0: off)
  bool start_from_first_sample = true;  // false: identity start, as the paper
};

/// What the filter knows beyond the quaternion (x-io Fusion-style internal
/// states), for plots and for the hub's status display.
template <typename T>
struct RobustState {
  math::Vec3<T> bias = math::Vec3<T>::Zero();        // rad/s, sensor frame
  math::Vec3<T> bias_sigma = math::Vec3<T>::Zero();  // rad/s, sqrt(diag P)
  bool rest = false;
  T rest_duration = 0;           // s
  T heading_offset = 0;          // rad: delta, the rotation I -> ENU about the vertical
  T inclination_correction = 0;  // rad: size of this step's inclination correction
  T heading_innovation = 0;      // rad: last magnetometer azimuth minus delta
  T mag_norm = 0;                // |m| of the last magnetometer sample
  T mag_dip = 0;                 // rad, dip of the last sample (negative: field points down)
  T mag_ref_norm = 0;            // learned reference
  T mag_ref_dip = 0;             // rad
  bool mag_ref_valid = false;
  bool mag_disturbed = false;
  T mag_disturbed_duration = 0;          // s
  T mag_undisturbed_duration = 0;        // s
  std::uint32_t mag_reject_reasons = 0;  // kFlagMagDisturbed* bits of the last mag sample
};

namespace detail {
/// First-order low-pass coefficient 1 - exp(-dt / tau) for one time
/// constant: exact at any rate, so a time constant means the same at 100 Hz
/// and 1 kHz. Cached for the last dt, as a steady clock repeats its step.
template <typename T>
class LowPassCoefficient {
 public:
  explicit LowPassCoefficient(double tau = 0) : tau_(T(tau)) {}
  T operator()(T dt) {
    if (dt != dt_) {
      dt_ = dt;
      a_ = tau_ > T(0) ? -std::expm1(-dt / tau_) : T(1);
    }
    return a_;
  }

 private:
  T tau_;
  T dt_ = T(-1);
  T a_ = T(1);
};

/// Second-order Butterworth low-pass (damping 1/sqrt(2)) of a 3-vector,
/// parameterised by its mean delay tau (the DC group delay 2 zeta / omega):
/// omega = sqrt(2) / tau. For the same delay as a cascade of two first-order
/// stages it passes half the power of slow oscillations above 1/tau (its
/// gain falls as 2 / (omega tau)^2 instead of 4 / (omega tau)^2), which is
/// what body acceleration in the near-inertial frame is. Discretised exactly
/// (zero-order hold, matrix exponential of the state [y, y']) for the
/// measured dt, so tau means the same at every rate; the update is written
/// as increments so that float keeps its precision when dt << tau.
template <typename T>
class ButterworthLowPass {
 public:
  using Vec3 = math::Vec3<T>;
  explicit ButterworthLowPass(double tau = 0) : tau_(tau) {}
  void reset(const Vec3& y0) {
    y_ = y0;
    v_.setZero();
  }
  const Vec3& value() const { return y_; }
  void update(const Vec3& u, T dt) {
    if (dt != dt_) coefficients(dt);
    const Vec3 e = u - y_;
    const Vec3 dy = c_y_e_ * e + c_y_v_ * v_;
    v_ += c_v_e_ * e - c_v_v_ * v_;
    y_ += dy;
  }

 private:
  void coefficients(T dt) {
    dt_ = dt;
    if (!(tau_ > 0)) {  // no filtering
      c_y_e_ = T(1);
      c_y_v_ = c_v_e_ = T(0);
      c_v_v_ = T(1);
      return;
    }
    // x = [y - u, y'], x' = A x with A = [[0, 1], [-w^2, -2 zeta w]];
    // exp(A t) for zeta = 1/sqrt(2): sigma = w_d = w / sqrt(2).
    const double w = std::sqrt(2.0) / tau_, s = w / std::sqrt(2.0), t = double(dt);
    const double e = std::exp(-s * t), c = std::cos(s * t), sn = std::sin(s * t);
    const double p00 = e * (c + sn), p01 = e * sn / s, p10 = -e * (w * w / s) * sn,
                 p11 = e * (c - sn);
    c_y_e_ = T(1.0 - p00);  // y_new = y + (1 - p00) (u - y) + p01 y'
    c_y_v_ = T(p01);
    c_v_e_ = T(-p10);  // y'_new = y' - p10 (u - y) - (1 - p11) y'
    c_v_v_ = T(1.0 - p11);
  }
  double tau_;
  T dt_ = T(-1);
  T c_y_e_ = 1, c_y_v_ = 0, c_v_e_ = 0, c_v_v_ = 1;
  Vec3 y_ = Vec3::Zero(), v_ = Vec3::Zero();
};
}  // namespace detail

template <typename T>
class RobustFilter final : public OrientationFilter<T> {
 public:
  using Vec3 = math::Vec3<T>;
  using Mat3 = math::Mat3<T>;

  explicit RobustFilter(RobustParams p = {})
      : p_(p),
        c_(constants(p)),
        // Two cascaded first-order stages of tau/2 each: the same mean delay
        // as one stage of tau, with a steeper roll-off above 1/tau.
        a_acc_(p.tau_acc / 2),
        a_rest_(p.rest_tau_lp),
        a_bias_(p.bias_tau_lp),
        a_ref_(p.mag_ref_tau),
        a_learn_(p.mag_ref_learn_s / 4),
        a_heading_(p.tau_mag),
        a_heading_fast_(std::min(p.mag_fast_tau, p.tau_mag)),
        a_candidate_(p.mag_new_field_tau),
        acc_bw_(p.tau_acc) {
    reset();
  }

  const char* name() const override { return "robust"; }
  bool initialised() const override { return started_; }
  std::uint32_t flags() const override { return flags_; }
  const RobustParams& params() const { return p_; }
  const RobustState<T>& state() const { return s_; }

  void reset() override {
    gate_.reset();
    started_ = false;
    q_gyro_ = q_inc_ = math::identity_quat<T>();
    acc_lp1_ = acc_lp2_ = Vec3::Zero();
    gyr_rest_lp_ = acc_rest_lp_ = Vec3::Zero();
    corr_lp_ = Vec3::Zero();
    r_lp_ = Mat3::Identity();
    bias_p_ = Mat3::Identity() * c_.sigma0_sq;
    heading_set_ = false;
    fast_left_ = 0;
    since_mag_ = 0;
    since_start_ = 0;
    start_wait_ = 0;
    bias_elapsed_ = 0;
    seeded_reference_ = false;
    cand_norm_ = cand_dip_ = 0;
    cand_valid_ = false;
    s_ = RobustState<T>{};
    s_.bias_sigma.setConstant(std::sqrt(c_.sigma0_sq));
    set_heading(T(0));
    q_out_ = math::identity_quat<T>();
  }

  /// Start (or continue) with what another run of the filter learned: its
  /// gyro bias and uncertainty and its magnetic reference. For the backward
  /// pass of an offline run, seeded from the forward pass's end (time runs
  /// backwards there, so the bias changes sign: time_reversed = true).
  void seed_from(const RobustFilter& other, bool time_reversed) {
    s_.bias = time_reversed ? Vec3(-other.s_.bias) : other.s_.bias;
    bias_p_ = other.bias_p_;
    s_.bias_sigma = other.s_.bias_sigma;
    if (other.s_.mag_ref_valid) {
      s_.mag_ref_norm = other.s_.mag_ref_norm;
      s_.mag_ref_dip = other.s_.mag_ref_dip;
      s_.mag_ref_valid = true;
      seeded_reference_ = true;
    }
  }

  /// Forget the heading: the next accepted magnetometer sample sets it fully.
  void reset_heading() {
    heading_set_ = false;
    s_.mag_disturbed_duration = 0;
  }

  Quat<T> quaternion() const override { return q_out_; }

  void update(const ImuSample<T>& in) override {
    const auto g = gate_.check(in);
    flags_ = g.flags;
    if (!g.use_gyr) return;
    const bool mag_ok = g.use_mag && p_.use_magnetometer;
    if (!started_) {
      start(in, g.use_acc, mag_ok, g.dt);
      return;
    }
    const T dt = g.dt;
    since_mag_ += dt;
    since_start_ += dt;

    // Gyro frame: strapdown integration of the bias-corrected rate (Eq. 8).
    q_gyro_ = math::quat_normalized(math::quat_multiply(
        q_gyro_, math::quat_from_rotation_vector<T>(Vec3((in.gyr - s_.bias) * dt))));

    Vec3 correction = Vec3::Zero();  // earth-frame correction this step, rad
    if (g.use_acc) {
      detect_rest(in, dt);
      correction += correct_inclination(in.acc, dt);
    }
    const Quat<T> q_ig = math::quat_multiply(q_inc_, q_gyro_);  // sensor -> I
    r_ig_ = math::rotation_matrix(q_ig);
    bool heading_corrected = false;
    if (mag_ok) {
      const T before = s_.heading_offset;
      heading_corrected = correct_heading(in.mag);
      if (heading_corrected) correction[2] = wrap(s_.heading_offset - before);
    }
    q_out_ = compose(q_ig);
    if (p_.bias_at_rest || p_.bias_in_motion) update_bias(dt, correction, heading_corrected);
    if (s_.rest) flags_ |= kFlagRest;
  }

 private:
  static constexpr double kPi = 3.14159265358979323846;
  static T deg(double d) { return T(d * kPi / 180.0); }  // construction only: double maths
  // Arguments are within a turn or two of the range: a loop, not fmod (a
  // library call in software float on the node; math::wrap_angle elsewhere).
  static T wrap(T a) {
    const T pi = T(kPi);
    while (a > pi) a -= T(2) * pi;
    while (a <= -pi) a += T(2) * pi;
    return a;
  }
  /// Sets delta and its cached trigonometry (one sin/cos pair per change).
  void set_heading(T delta) {
    s_.heading_offset = delta;
    const T c = std::cos(delta / T(2)), sn = std::sin(delta / T(2));
    q_head_ = Quat<T>(c, T(0), T(0), sn);
    head_cos_ = c * c - sn * sn;
    head_sin_ = T(2) * c * sn;
  }
  /// Sensor -> ENU from sensor -> I (q_inclination (x) q_gyro).
  Quat<T> compose(const Quat<T>& q_ig) const {
    return math::quat_normalized(math::quat_multiply(q_head_, q_ig));
  }

  void start(const ImuSample<T>& in, bool acc_ok, bool mag_ok, T dt) {
    if (!acc_ok) return;  // wait for a sample that gives the inclination
    // A first sample taken during a tap or a jolt would start the filter
    // tens of degrees off: wait (up to half a second) for one near 1 g.
    start_wait_ += dt;
    if (std::abs(in.acc.norm() - T(math::kStandardGravity)) > T(0.1 * math::kStandardGravity) &&
        start_wait_ < T(0.5))
      return;
    Quat<T> q = math::identity_quat<T>();
    if (p_.start_from_first_sample) {
      if (!(mag_ok && orientation_from_acc_mag(in.acc, in.mag, q))) orientation_from_acc(in.acc, q);
    }
    q_gyro_ = q;
    q_inc_ = math::identity_quat<T>();
    set_heading(T(0));
    const Vec3 a_g = math::rotate(q_gyro_, in.acc);
    acc_lp1_ = acc_lp2_ = a_g;
    acc_bw_.reset(a_g);
    gyr_rest_lp_ = in.gyr;
    acc_rest_lp_ = in.acc;
    heading_set_ = p_.start_from_first_sample && mag_ok;
    r_ig_ = math::rotation_matrix(q_gyro_);
    if (mag_ok) {
      Vec3 m_i;
      measure_field(in.mag, m_i);
      if (!seeded_reference_) learn_reference();
      since_mag_ = 0;
    }
    q_out_ = compose(q_gyro_);  // q_inclination is the identity at the start
    started_ = true;
  }

  /// Rest: gyro and accelerometer both stay close to their low-pass for
  /// rest_min_duration_s.
  void detect_rest(const ImuSample<T>& in, T dt) {
    const T a = a_rest_(dt);
    gyr_rest_lp_ += a * (in.gyr - gyr_rest_lp_);
    acc_rest_lp_ += a * (in.acc - acc_rest_lp_);
    const T tg2 = c_.rest_gyr_sq, ta2 = c_.rest_acc_sq;
    // Deviation from the low-pass alone would take a slow, smooth turn for
    // rest: the mean rate (bias removed) must be small as well.
    const bool still = (in.gyr - gyr_rest_lp_).squaredNorm() < tg2 &&
                       (gyr_rest_lp_ - s_.bias).squaredNorm() < tg2 &&
                       (in.acc - acc_rest_lp_).squaredNorm() < ta2;
    s_.rest_duration = still ? s_.rest_duration + dt : T(0);
    s_.rest = s_.rest_duration >= c_.rest_min;
  }

  /// Turns q_inclination about a horizontal axis so that the low-passed
  /// specific force in the gyro frame points up. Returns the correction as an
  /// earth-frame rotation vector.
  Vec3 correct_inclination(const Vec3& acc, T dt) {
    s_.inclination_correction = 0;
    if (c_.acc_reject > T(0) && std::abs(acc.norm() - T(math::kStandardGravity)) > c_.acc_reject)
      return Vec3::Zero();
    const Vec3 a_g = math::rotate(q_gyro_, acc);
    if (p_.acc_butterworth) {
      acc_bw_.update(a_g, dt);
      acc_lp2_ = acc_bw_.value();
    } else {
      const T a = a_acc_(dt);
      acc_lp1_ += a * (a_g - acc_lp1_);
      acc_lp2_ += a * (acc_lp1_ - acc_lp2_);
    }
    const T n = acc_lp2_.norm();
    if (!(n > T(1e-6))) return Vec3::Zero();
    const Vec3 v = acc_lp2_ / n;  // in G
    // q_inclination is the shortest rotation taking v onto up, about
    // (v x up) = (v_y, -v_x, 0): q = normalise([1 + v_z, v_y, -v_x, 0]), no
    // trigonometry needed. It is recomputed from v every step rather than
    // corrected step by step: chained corrections about ever-changing
    // horizontal axes would add up to a turn about the vertical (the
    // geometric phase of the path), a heading drift under strong shaking.
    if (v[2] <= T(-0.999)) return Vec3::Zero();  // upside-down lp: leave it to the next steps
    const Quat<T> q_new = math::quat_normalized(Quat<T>(T(1) + v[2], v[1], -v[0], T(0)));
    Quat<T> qc = math::quat_multiply(q_new, math::quat_conjugate(q_inc_));
    if (qc[0] < T(0)) qc = -qc;
    q_inc_ = q_new;
    // Rotation vector of this step's (small) change: 2 asin(|qc_v|) ~
    // 2 |qc_v| to third order, far inside the noise for one step.
    const Vec3 rv_i = T(2) * qc.template tail<3>();
    s_.inclination_correction = rv_i.norm();
    // Express in ENU (the heading factor turns I about the vertical).
    return Vec3(head_cos_ * rv_i[0] - head_sin_ * rv_i[1],
                head_sin_ * rv_i[0] + head_cos_ * rv_i[1], T(0));
  }

  /// The field in I (the earth frame up to heading), its norm and dip.
  /// Returns the horizontal magnitude.
  T measure_field(const Vec3& mag, Vec3& m_i) {
    m_i = r_ig_ * mag;
    const T h = std::sqrt(m_i[0] * m_i[0] + m_i[1] * m_i[1]);
    s_.mag_norm = m_i.norm();
    s_.mag_dip = std::atan2(m_i[2], h);
    return h;
  }
  /// kFlagMagDisturbedNorm / Dip when the last sample's field is off a
  /// (reference or candidate) norm and dip by more than the thresholds.
  std::uint32_t field_deviation(T norm, T dip) const {
    std::uint32_t r = 0;
    if (std::abs(s_.mag_norm - norm) > c_.norm_th * norm) r |= kFlagMagDisturbedNorm;
    if (std::abs(s_.mag_dip - dip) > c_.dip_th) r |= kFlagMagDisturbedDip;
    return r;
  }
  /// A (reference or candidate) norm and dip low-passed toward the last sample.
  void follow_field(T a, T& norm, T& dip) const {
    norm += a * (s_.mag_norm - norm);
    dip += a * (s_.mag_dip - dip);
  }
  void learn_reference() {
    s_.mag_ref_norm = s_.mag_norm;
    s_.mag_ref_dip = s_.mag_dip;
    s_.mag_ref_valid = true;
  }

  /// Heading correction about the vertical, with disturbance checks. Returns
  /// whether the heading offset was corrected.
  bool correct_heading(const Vec3& mag) {
    const T dt_mag = since_mag_;
    since_mag_ = 0;
    Vec3 m_i;
    const T h = measure_field(mag, m_i);
    if (!(h > T(1e-6) * s_.mag_norm)) return false;  // field vertical: no azimuth
    const T azimuth = std::atan2(m_i[0], m_i[1]);    // of the field, clockwise from I's y
    if (!s_.mag_ref_valid) learn_reference();

    s_.heading_innovation = wrap(azimuth - s_.heading_offset);
    std::uint32_t reasons = 0;
    const bool learning = !seeded_reference_ && since_start_ < c_.learn_s;
    if (learning) {
      // The dip is only as good as the inclination, which is still settling
      // right after the start: learn the reference quickly, reject nothing.
      follow_field(a_learn_(dt_mag), s_.mag_ref_norm, s_.mag_ref_dip);
    } else if (p_.mag_rejection) {
      reasons = field_deviation(s_.mag_ref_norm, s_.mag_ref_dip);
      if (heading_set_ && c_.innov_th > T(0) && std::abs(s_.heading_innovation) > c_.innov_th)
        reasons |= kFlagMagDisturbedInnovation;
    }
    s_.mag_reject_reasons = reasons;

    if (reasons != 0) {
      s_.mag_disturbed = true;
      s_.mag_disturbed_duration += dt_mag;
      s_.mag_undisturbed_duration = 0;
      track_candidate(dt_mag);
      if (s_.mag_disturbed_duration >= c_.max_rejection && cand_valid_ &&
          field_deviation(cand_norm_, cand_dip_) == 0) {
        // The field has changed for good (a new room, a magnet that stays):
        // take it as the reference and converge quickly.
        s_.mag_ref_norm = cand_norm_;
        s_.mag_ref_dip = cand_dip_;
        s_.mag_disturbed = false;
        s_.mag_disturbed_duration = 0;
        fast_left_ = c_.fast_duration;
      } else {
        flags_ |= kFlagMagRejected | reasons;
        return false;
      }
    } else {
      cand_valid_ = false;
      if (s_.mag_disturbed) {
        s_.mag_undisturbed_duration += dt_mag;
        if (s_.mag_undisturbed_duration < c_.min_undisturbed) {
          flags_ |= kFlagMagRejected;
          return false;
        }
        s_.mag_disturbed = false;
        if (s_.mag_disturbed_duration > c_.fast_duration) fast_left_ = c_.fast_duration;
        s_.mag_disturbed_duration = 0;
      }
      // The reference follows the accepted field slowly (indoor fields vary
      // with position).
      follow_field(a_ref_(dt_mag), s_.mag_ref_norm, s_.mag_ref_dip);
    }

    if (!heading_set_) {
      set_heading(azimuth);
      heading_set_ = true;
    } else {
      const T k = fast_left_ > 0 ? a_heading_fast_(dt_mag) : heading_gain(dt_mag);
      fast_left_ -= dt_mag;
      set_heading(wrap(s_.heading_offset + k * s_.heading_innovation));
    }
    flags_ |= kFlagMagUsed;
    return true;
  }

  /// Heading gain for one magnetometer step. With mag_confidence_norm /
  /// _dip_deg set, the time constant grows with how far the sample's norm
  /// and dip are from the learned reference: a field whose norm or dip has
  /// moved has most likely turned as well, so it is trusted less, smoothly
  /// instead of all-or-nothing (the thresholds still reject outright).
  /// tau = tau_mag (1 + (dn / sn)^2 + (dd / sd)^2).
  T heading_gain(T dt_mag) {
    if (!(c_.conf_norm > T(0)) && !(c_.conf_dip > T(0))) return a_heading_(dt_mag);
    T x = T(1);
    if (c_.conf_norm > T(0) && s_.mag_ref_norm > T(0)) {
      const T dn = (s_.mag_norm - s_.mag_ref_norm) / (s_.mag_ref_norm * c_.conf_norm);
      x += dn * dn;
    }
    if (c_.conf_dip > T(0)) {
      const T dd = (s_.mag_dip - s_.mag_ref_dip) / c_.conf_dip;
      x += dd * dd;
    }
    // 1 - exp(-dt / (tau x)); dt << tau, so the first-order term is exact to
    // well below the noise and costs no exp per sample.
    const T r = dt_mag / (c_.tau_mag * x);
    return r * (T(1) - T(0.5) * r);
  }

  void track_candidate(T dt_mag) {
    if (!cand_valid_) {
      cand_norm_ = s_.mag_norm;
      cand_dip_ = s_.mag_dip;
      cand_valid_ = true;
      return;
    }
    follow_field(a_candidate_(dt_mag), cand_norm_, cand_dip_);
  }

  /// Kalman update of the gyro bias. correction: this step's earth-frame
  /// correction (rad); its z part is meaningful only if heading_corrected.
  void update_bias(T dt, const Vec3& correction, bool heading_corrected) {
    const T bmax = c_.bias_max;
    // Sensor -> ENU: the heading turn applied to the rows of sensor -> I.
    Mat3 r_now;
    r_now.row(0) = head_cos_ * r_ig_.row(0) - head_sin_ * r_ig_.row(1);
    r_now.row(1) = head_sin_ * r_ig_.row(0) + head_cos_ * r_ig_.row(1);
    r_now.row(2) = r_ig_.row(2);
    // Low-pass the correction rate and the rotation with the same filter, so
    // that the two stay consistent (the corrections lag the drift).
    const Vec3 rate = correction / dt;
    const T a = a_bias_(dt);
    corr_lp_[0] += a * (rate[0] - corr_lp_[0]);
    corr_lp_[1] += a * (rate[1] - corr_lp_[1]);
    if (heading_corrected) corr_lp_[2] += a * (rate[2] - corr_lp_[2]);
    r_lp_ += a * (r_now - r_lp_);
    if (s_.rest) corr_lp_.setZero();  // at rest the corrections say nothing new

    // The Kalman step runs at most every kBiasStep seconds whatever the sample
    // rate (the bias changes over minutes): one cost per second at 100 Hz and
    // at 1 kHz. Its noise terms scale with the time it covers.
    bias_elapsed_ += dt;
    if (bias_elapsed_ < T(kBiasStep)) return;
    const T dtk = bias_elapsed_;
    bias_elapsed_ = 0;

    // Predict: the true bias wanders (random walk).
    bias_p_.diagonal().array() += c_.drift_sq * dtk;
    bias_p_.diagonal() = bias_p_.diagonal().cwiseMin(c_.sigma0_sq);

    if (s_.rest && p_.bias_at_rest) {
      // z = low-passed gyro = b + noise; H = I. R = density^2 / dt keeps the
      // information per second independent of the rate.
      const Mat3 s = bias_p_ + Mat3::Identity() * (c_.rest_noise_sq / dtk);
      const Mat3 k = bias_p_ * s.inverse();
      s_.bias += k * (gyr_rest_lp_ - s_.bias);
      bias_p_ = (Mat3::Identity() - k) * bias_p_;
    } else if (!s_.rest && p_.bias_in_motion &&
               corr_lp_.template head<2>().squaredNorm() < T(4) * bmax * bmax) {
      // (A correction far faster than any plausible bias is the filter
      // converging from a wrong start, not gyro bias.)
      // A residual bias e drifts the gyro frame at r e in ENU; the
      // corrections cancel it: -corr_lp = r_lp e. Heading rows count only
      // while the magnetometer is in use.
      Vec3 rdiag = Vec3::Constant(c_.motion_noise_sq / dtk);
      if (!p_.bias_motion_heading || !p_.use_magnetometer || s_.mag_disturbed || !heading_set_)
        rdiag[2] = T(1e12);
      const Mat3 s = r_lp_ * bias_p_ * r_lp_.transpose() + Mat3(rdiag.asDiagonal());
      const Mat3 k = bias_p_ * r_lp_.transpose() * s.inverse();
      s_.bias += k * (-corr_lp_);
      bias_p_ = (Mat3::Identity() - k * r_lp_) * bias_p_;
    }
    s_.bias = s_.bias.cwiseMax(-bmax).cwiseMin(bmax);
    s_.bias_sigma = bias_p_.diagonal().cwiseSqrt();
  }

  /// The parameters the update needs, in T and in SI units (radians), so
  /// that a float build does no double arithmetic per sample.
  struct Constants {
    T sigma0_sq, drift_sq, rest_noise_sq, motion_noise_sq, bias_max;
    T rest_gyr_sq, rest_acc_sq, rest_min, acc_reject;
    T learn_s, norm_th, dip_th, innov_th, max_rejection, min_undisturbed, fast_duration;
    T tau_mag, conf_norm, conf_dip;
  };
  static Constants constants(const RobustParams& p) {
    const auto sq = [](T x) { return x * x; };
    return {sq(deg(p.bias_sigma_init_dps)),
            sq(deg(p.bias_drift_dps)),
            sq(deg(p.bias_rest_noise)),
            sq(deg(p.bias_motion_noise)),
            deg(p.bias_max_dps),
            sq(deg(p.rest_gyr_threshold_dps)),
            sq(T(p.rest_acc_threshold)),
            T(p.rest_min_duration_s),
            T(p.acc_reject),
            T(p.mag_ref_learn_s),
            T(p.mag_norm_threshold),
            deg(p.mag_dip_threshold_deg),
            deg(p.mag_innovation_threshold_deg),
            T(p.mag_max_rejection_s),
            T(p.mag_min_undisturbed_s),
            T(p.mag_fast_duration_s),
            T(p.tau_mag),
            T(p.mag_confidence_norm),
            deg(p.mag_confidence_dip_deg)};
  }

  RobustParams p_;
  Constants c_;
  InputGate<T> gate_;
  RobustState<T> s_;
  bool started_ = false;
  std::uint32_t flags_ = 0;
  Quat<T> q_gyro_, q_inc_;
  Vec3 acc_lp1_, acc_lp2_, gyr_rest_lp_, acc_rest_lp_, corr_lp_;
  Mat3 r_lp_, bias_p_, r_ig_ = Mat3::Identity();
  bool heading_set_ = false;
  T fast_left_ = 0, since_mag_ = 0, since_start_ = 0, start_wait_ = 0;
  T cand_norm_ = 0, cand_dip_ = 0;
  T bias_elapsed_ = 0;
  bool seeded_reference_ = false;
  static constexpr double kBiasStep = 0.0095;  // s: just under 100 Hz's step
  bool cand_valid_ = false;
  Quat<T> q_head_, q_out_;
  T head_cos_ = 1, head_sin_ = 0;
  detail::LowPassCoefficient<T> a_acc_, a_rest_, a_bias_, a_ref_, a_learn_, a_heading_,
      a_heading_fast_, a_candidate_;
  detail::ButterworthLowPass<T> acc_bw_;
};

}  // namespace mimu::fusion
