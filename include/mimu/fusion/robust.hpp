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
//     low-passed rotation, as a 3-state Kalman update. All of the bias
//     work but summing each step's correction runs once per 0.1 s of time
//     (10 Hz whatever the sample rate: the same cost per second at 100 Hz
//     and 1 kHz), on the corrections summed over that time.
//   - Magnetic rejection: norm and dip thresholds as in VQF (the dip kept
//     as its cosine and sine and compared by a dot product, no arctangent
//     per sample), an optional
//     heading-innovation check, an optional heading time constant that grows
//     smoothly with the field's deviation from the reference
//     (mag_confidence_*), the reference following accepted samples with its
//     own time constant, and per-sample reason flags.
//   - The heading correction and its disturbance bookkeeping run once per
//     0.02 s of time on the mean of the field samples expressed in I (which
//     does not turn with the sensor), per sample near a disturbance.
//   - An optional stance-phase gravity update for a sensor on a foot
//     (stance_update; the references are at RobustParams): while the foot
//     stands still, the low-passed specific force is pulled to the measured
//     one, which is then gravity alone.
//   - A start that waits (up to 0.5 s) for an accelerometer sample near 1 g,
//     and seed() from another run's learned state for offline backward
//     passes.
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
#include <array>
#include <cmath>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/initial_orientation.hpp"
#include "mimu/math/units.hpp"

namespace mimu::fusion {

/// Parameters of the robust filter. All gains are time constants (seconds) or
/// noise densities, never per-sample values. Defaults (= config/robust_tuned.json):
/// VQF's where the design is VQF's; the rest are rounded outputs of `mimu tune`
/// on BROAD, whose held-out quality `mimu eval --cv trial` measures. The
/// in-motion bias is read off the inclination corrections only, as in VQF:
/// the heading corrections carry every magnetic disturbance that passes the
/// checks, so they are no bias measurement (bias_motion_heading false). Its
/// noise grows with the rotation rate: gyro scale-factor and axis
/// misalignment errors turn the gyro frame at a rate proportional to the
/// rotation rate, which the corrections cannot tell from bias, so the
/// measurement's variance is scaled by 1 + (|w| / bias_motion_rate_dps)^2.
/// It is weighted very little by default (bias_motion_noise 10): weighted
/// enough to take BROAD's inclination below VQF's (0.1), it reads the
/// periodic body acceleration of a simulated walk, which correlates with the
/// leg's rotation, as bias and costs the simulated suit 0.09 deg (README
/// "Accuracy"). 100 deg/s is a round value picked after seeing the trials.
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
  double bias_motion_rate_dps = 100.0;  // deg/s: rotation rate that doubles its variance (0: off)
  double bias_rest_noise = 0.02;        // deg/s * sqrt(s): density of the rest measurement
  double bias_tau_lp = 1.5;             // s: low-pass of the corrections read as bias
  bool bias_motion_heading = false;     // heading corrections count as a bias measurement too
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

  // Stance-phase gravity update, for a sensor on a foot (off by default).
  // A foot stands still on the ground for part of every stance; its sensor
  // then has no velocity and no acceleration, so its specific force is
  // gravity alone, without the body or centripetal acceleration that the
  // tau_acc low-pass passes in part (a sustained turn's centripetal
  // acceleration turns with the heading, slowly enough to pass). In such a
  // window the low-passed specific force is pulled toward the measured one
  // with a short time constant, so the inclination rests on the stances.
  // The detector is the zero-velocity detector of pedestrian dead reckoning
  // (a short window of low rate and specific force near g): E. Foxlin,
  // "Pedestrian tracking with shoe-mounted inertial sensors", IEEE Computer
  // Graphics and Applications 25(6) (2005) 38-46, doi:10.1109/MCG.2005.140;
  // I. Skog, P. Handel, J.-O. Nilsson and J. Rantakokko, "Zero-velocity
  // detection: an algorithm evaluation", IEEE Transactions on Biomedical
  // Engineering 57(11) (2010) 2657-2666, doi:10.1109/TBME.2010.2060723.
  bool stance_update = false;
  // deg/s: |w - bias| below this. A foot rolling over its heel or toes turns
  // at hundreds of deg/s, and its sensor, off the contact point by a lever
  // r ~ 0.1 m, then accelerates at about (dw/dt) r; at 30 deg/s the
  // centripetal part w^2 r is below 0.03 m/s^2 (0.15 deg of tilt).
  double stance_gyr_threshold_dps = 30.0;
  // m/s^2: | |a| - g | below this, about seven times a MEMS
  // accelerometer's noise per sample at 1 kHz (ICM-20602: 0.03 m/s^2), so a
  // still foot passes. It rejects the impacts and the vertical
  // accelerations of lift-off and landing; a horizontal acceleration h changes
  // |a| only by h^2 / 2g, which the rate threshold and the minimum duration
  // catch instead (a foot that keeps still is not accelerating). At
  // 0.5 m/s^2 the simulated walking foot came out worse than without the
  // update (docs/experiments.md).
  double stance_acc_threshold = 0.2;
  // s: both conditions this long before the pull starts: longer than an
  // impact's ringing and a swing's turning point, shorter than a running
  // foot's flat phase (about 0.07 s at 3.2 m/s).
  double stance_min_duration_s = 0.02;
  // s: time constant of the pull toward the measured specific force. A
  // running foot's flat phase holds 3.5 of them, so each stance takes out
  // most of what the low-pass gathered since the last (a walking foot's
  // stands far longer); the sensor noise averaged over 0.02 s is far below
  // the tilt it removes.
  double stance_tau = 0.02;
};

namespace detail {
/// The changing part of a second-order low-pass: its output and the
/// output's rate.
template <typename T>
struct ButterworthState {
  math::Vec3<T> y = math::Vec3<T>::Zero();
  math::Vec3<T> v = math::Vec3<T>::Zero();
};
}  // namespace detail

/// Everything of the robust filter that changes while it runs (VQF keeps its
/// Params, State and Coefficients apart the same way): state() and
/// set_state() save and restore a run exactly, and the first block is what
/// visit_internal_states() reports (x-io Fusion-style internal states).
template <typename T>
struct RobustState {
  math::Vec3<T> bias = math::Vec3<T>::Zero();        // rad/s, sensor frame
  math::Vec3<T> bias_sigma = math::Vec3<T>::Zero();  // rad/s, sqrt(diag P)
  bool rest = false;
  T rest_duration = 0;           // s
  T heading_offset = 0;          // rad: delta, the rotation I -> ENU about the vertical
  T inclination_correction = 0;  // rad: size of this step's inclination correction
  T heading_innovation = 0;      // rad: last magnetometer azimuth minus delta
  // Dips are kept as cosine and sine (the cosine is >= 0: a dip lies within
  // +-90 deg), so that comparing and low-passing them needs no arctangent.
  T mag_norm = 0;                      // |m| of the last magnetometer sample
  T mag_dip_cos = 1, mag_dip_sin = 0;  // of its dip (negative sine: field points down)
  T mag_ref_norm = 0;                  // learned reference
  T mag_ref_dip_cos = 1, mag_ref_dip_sin = 0;
  bool mag_ref_valid = false;
  bool mag_disturbed = false;
  T mag_disturbed_duration = 0;          // s
  T mag_undisturbed_duration = 0;        // s
  std::uint32_t mag_reject_reasons = 0;  // kFlagMagDisturbed* bits of the last mag sample
  T stance_duration = 0;                 // s: time within the stance thresholds

  // The rest of the running state.
  typename InputGate<T>::State gate;
  bool started = false;
  std::uint32_t flags = 0;
  Quat<T> q_gyro = math::identity_quat<T>();  // sensor -> G
  Quat<T> q_inc = math::identity_quat<T>();   // G -> I
  Quat<T> q_head = math::identity_quat<T>();  // I -> ENU, from heading_offset
  Quat<T> q_out = math::identity_quat<T>();   // sensor -> ENU
  T head_cos = 1, head_sin = 0;               // of heading_offset
  std::uint32_t heading_turns = 0;            // small turns since the last exact sin/cos
  math::Vec3<T> acc_lp1 = math::Vec3<T>::Zero(), acc_lp2 = math::Vec3<T>::Zero();
  detail::ButterworthState<T> acc_bw;
  math::Vec3<T> gyr_rest_lp = math::Vec3<T>::Zero(), acc_rest_lp = math::Vec3<T>::Zero();
  math::Vec3<T> corr_lp = math::Vec3<T>::Zero();
  math::Vec3<T> corr_sum = math::Vec3<T>::Zero();  // corrections since the last bias step, rad
  bool corr_heading = false;                       // a heading correction among them
  math::Mat3<T> r_lp = math::Mat3<T>::Identity(), bias_p = math::Mat3<T>::Identity();
  // Sensor -> ENU rotation through the accelerometer's low-pass (one state
  // per column), what the inclination corrections respond to.
  std::array<detail::ButterworthState<T>, 3> r_acc{};
  bool r_acc_set = false;
  T rate_sq = 0;     // integral of the squared rotation rate over the bias block
  T rate_sq_lp = 0;  // (rad/s)^2: its mean, low-passed as the corrections are
  Quat<T> q_ig = math::identity_quat<T>();  // sensor -> I
  bool heading_set = false;
  T fast_left = 0, since_mag = 0, since_start = 0, start_wait = 0;
  T cand_norm = 0, cand_dip_cos = 1, cand_dip_sin = 0;
  bool cand_valid = false;
  T bias_elapsed = 0;
  math::Vec3<T> mag_sum = math::Vec3<T>::Zero();  // fields in I since the last heading step
  std::uint32_t mag_count = 0;
  std::uint32_t mag_flags = 0;  // kFlagMag* of the last heading step
  bool seeded_reference = false;
};

namespace detail {
/// First-order low-pass coefficient 1 - exp(-dt / tau) for one time
/// constant: exact at any rate, so a time constant means the same at 100 Hz
/// and 1 kHz. Cached for the last two steps: a steady clock repeats its
/// step, and timestamps rounded to the nanosecond alternate between two;
/// a jittery clock changes dt every sample, so small dt / tau take the
/// series instead of expm1.
template <typename T>
class LowPassCoefficient {
 public:
  explicit LowPassCoefficient(double tau = 0)
      : tau_(T(tau)), inv_tau_(tau > 0 ? T(1.0 / tau) : T(0)) {}
  T operator()(T dt) {
    if (dt == dt_[cur_]) return a_[cur_];
    cur_ ^= 1;
    if (dt != dt_[cur_]) {
      dt_[cur_] = dt;
      a_[cur_] = tau_ > T(0) ? one_minus_exp(dt * inv_tau_) : T(1);
    }
    return a_[cur_];
  }
  /// 1 - exp(-x). Below x = 0.05 (dt = tau / 20) the series to x^8, whose
  /// relative truncation error x^8 / 9! is 1e-16, at double rounding.
  static T one_minus_exp(T x) {
    if (!(x < T(0.05))) return -std::expm1(-x);
    // Horner form; reciprocals as constants (a division by a constant is
    // not turned into a multiplication for floating point).
    T r = T(1) - x * T(1.0 / 8);
    r = T(1) - x * T(1.0 / 7) * r;
    r = T(1) - x * T(1.0 / 6) * r;
    r = T(1) - x * T(1.0 / 5) * r;
    r = T(1) - x * T(1.0 / 4) * r;
    r = T(1) - x * T(1.0 / 3) * r;
    r = T(1) - x * T(1.0 / 2) * r;
    return x * r;
  }

 private:
  T tau_, inv_tau_;
  T dt_[2] = {T(-1), T(-1)};
  T a_[2] = {T(1), T(1)};
  int cur_ = 0;
};

/// Coefficients of a second-order Butterworth low-pass (damping 1/sqrt(2))
/// of a 3-vector,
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
  /// One step of the filter whose state is st (kept by the caller).
  void update(ButterworthState<T>& st, const Vec3& u, T dt) {
    // Two cached steps: timestamps rounded to the nanosecond alternate
    // between two steps on a steady clock.
    if (dt != k_[cur_].dt) {
      cur_ ^= 1;
      if (dt != k_[cur_].dt) coefficients(dt, k_[cur_]);
    }
    const Coefficients& k = k_[cur_];
    for (int i = 0; i < 3; ++i) {
      const T e = u[i] - st.y[i], v = st.v[i];
      st.y[i] += k.c_y_e * e + k.c_y_v * v;
      st.v[i] += k.c_v_e * e - k.c_v_v * v;
    }
  }

 private:
  struct Coefficients {
    T dt = T(-1);
    T c_y_e = 1, c_y_v = 0, c_v_e = 0, c_v_v = 1;
  };
  void coefficients(T dt, Coefficients& k) const {
    k.dt = dt;
    if (!(tau_ > 0)) {  // no filtering
      k.c_y_e = T(1);
      k.c_y_v = k.c_v_e = T(0);
      k.c_v_v = T(1);
      return;
    }
    // x = [y - u, y'], x' = A x with A = [[0, 1], [-w^2, -2 zeta w]];
    // exp(A t) for zeta = 1/sqrt(2): sigma = w_d = w / sqrt(2).
    const double w = std::sqrt(2.0) / tau_, s = w / std::sqrt(2.0), t = double(dt);
    double ec = 1, es = 0;  // e^-st cos(st), e^-st sin(st)
    damped_cos_sin(s * t, ec, es);
    const double p00 = ec + es, p01 = es / s, p10 = -(w * w / s) * es, p11 = ec - es;
    k.c_y_e = T(1.0 - p00);  // y_new = y + (1 - p00) (u - y) + p01 y'
    k.c_y_v = T(p01);
    k.c_v_e = T(-p10);  // y'_new = y' - p10 (u - y) - (1 - p11) y'
    k.c_v_v = T(1.0 - p11);
  }
  /// e^-x cos(x) and e^-x sin(x), the real and imaginary parts of e^z for
  /// z = (-1 + i) x. For small x (a step far below tau; dt changes every
  /// sample with nanosecond-rounded timestamps or a jittery clock) the
  /// series of e^z to z^7, error |z|^8 / 8! < 1e-19 for x < 0.01, instead
  /// of three library calls.
  static void damped_cos_sin(double x, double& ec, double& es) {
    if (!(x < 0.01)) {
      const double e = std::exp(-x);
      ec = e * std::cos(x);
      es = e * std::sin(x);
      return;
    }
    // Horner in complex arithmetic: r = 1 + (z / k) r, from k = 7 down to
    // 1; (z / k) r = (x / k) (-1 + i) (re + i im).
    static constexpr double kInv[8] = {0,       1.0,     1.0 / 2, 1.0 / 3,
                                       1.0 / 4, 1.0 / 5, 1.0 / 6, 1.0 / 7};
    double re = 1, im = 0;
    for (int k = 7; k >= 1; --k) {
      const double xk = x * kInv[k];
      const double nr = 1 - xk * (re + im), ni = xk * (re - im);
      re = nr;
      im = ni;
    }
    ec = re;
    es = im;
  }
  double tau_;
  Coefficients k_[2];
  int cur_ = 0;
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
        a_stance_(p.stance_tau),
        acc_bw_(p.tau_acc),
        r_bw_(p.tau_acc) {
    reset();
  }

  const char* name() const override { return "robust"; }
  bool initialised() const override { return s_.started; }
  std::uint32_t flags() const override { return s_.flags; }
  const RobustParams& params() const { return p_; }

  /// The whole running state, to save a run and restore it with set_state().
  const RobustState<T>& state() const { return s_; }
  void set_state(const RobustState<T>& st) { s_ = st; }

  void reset() override {
    s_ = RobustState<T>{};
    s_.bias_p = Mat3::Identity() * c_.sigma0_sq;
    s_.bias_sigma.setConstant(std::sqrt(c_.sigma0_sq));
    set_heading(T(0));
  }

  void visit_internal_states(StateVisitor<T>& v) const override {
    v.vector("bias", s_.bias);              // rad/s
    v.vector("bias_sigma", s_.bias_sigma);  // rad/s
    v.flag("rest", s_.rest);
    v.scalar("rest_duration_s", s_.rest_duration);
    v.scalar("heading_offset_rad", s_.heading_offset);
    v.scalar("inclination_correction_rad", s_.inclination_correction);
    v.scalar("heading_innovation_rad", s_.heading_innovation);
    v.scalar("mag_norm", s_.mag_norm);
    v.scalar("mag_dip_rad", std::atan2(s_.mag_dip_sin, s_.mag_dip_cos));
    v.scalar("mag_ref_norm", s_.mag_ref_norm);
    v.scalar("mag_ref_dip_rad", std::atan2(s_.mag_ref_dip_sin, s_.mag_ref_dip_cos));
    v.flag("mag_ref_valid", s_.mag_ref_valid);
    v.flag("mag_disturbed", s_.mag_disturbed);
    v.scalar("mag_disturbed_duration_s", s_.mag_disturbed_duration);
    v.scalar("mag_undisturbed_duration_s", s_.mag_undisturbed_duration);
    v.scalar("mag_reject_reasons", T(s_.mag_reject_reasons));
    if (p_.stance_update) v.scalar("stance_duration_s", s_.stance_duration);
  }

  /// The gyro bias with its covariance and the magnetic reference.
  LearnedState<T> learned_state() const override {
    LearnedState<T> l;
    l.has_bias = true;
    l.bias = s_.bias;
    l.bias_covariance = s_.bias_p;
    l.has_mag_reference = s_.mag_ref_valid;
    l.mag_ref_norm = s_.mag_ref_norm;
    l.mag_ref_dip = std::atan2(s_.mag_ref_dip_sin, s_.mag_ref_dip_cos);
    return l;
  }

  /// Starts with another run's bias and magnetic reference. For the backward
  /// pass of an offline run, seeded from the forward pass's end (time runs
  /// backwards there, so the bias changes sign: time_reversed = true).
  void seed(const LearnedState<T>& l, bool time_reversed) override {
    if (l.has_bias) {
      s_.bias = time_reversed ? Vec3(-l.bias) : l.bias;
      s_.bias_p = l.bias_covariance;
      s_.bias_sigma = s_.bias_p.diagonal().cwiseSqrt();
    }
    if (l.has_mag_reference) {
      s_.mag_ref_norm = l.mag_ref_norm;
      s_.mag_ref_dip_cos = std::cos(l.mag_ref_dip);
      s_.mag_ref_dip_sin = std::sin(l.mag_ref_dip);
      s_.mag_ref_valid = true;
      s_.seeded_reference = true;
    }
  }

  /// Forget the heading: the next accepted magnetometer sample sets it fully.
  void reset_heading() {
    s_.heading_set = false;
    s_.mag_disturbed_duration = 0;
    s_.mag_sum.setZero();  // the next sample alone sets the heading
    s_.mag_count = 0;
  }

  Quat<T> quaternion() const override { return s_.q_out; }

  void update(const ImuSample<T>& in) override {
    const auto g = gate_.check(in, s_.gate);
    s_.flags = g.flags;
    if (!g.use_gyr) return;
    const bool mag_ok = g.use_mag && p_.use_magnetometer;
    if (!s_.started) {
      start(in, g.use_acc, mag_ok, g.dt);
      return;
    }
    const T dt = g.dt;
    s_.since_mag += dt;
    s_.since_start += dt;

    // Gyro frame: strapdown integration of the bias-corrected rate (Eq. 8).
    const Vec3 rv = (in.gyr - s_.bias) * dt;
    const T rv2 = rv.squaredNorm();
    s_.q_gyro = renormalised(math::quat_multiply(s_.q_gyro, small_rotation(rv, rv2)));
    // The squared rate integrated over time, |w|^2 dt = |w dt|^2 / dt.
    if (c_.rate_ref_sq > T(0) && p_.bias_in_motion) s_.rate_sq += rv2 / dt;

    Vec3 correction = Vec3::Zero();  // earth-frame correction this step, rad
    if (g.use_acc) {
      detect_rest(in, dt);
      correction += correct_inclination(in, dt);
    }
    s_.q_ig = horizontal_times(s_.q_inc, s_.q_gyro);  // sensor -> I
    bool heading_corrected = false;
    if (mag_ok) {
      const T before = s_.heading_offset;
      heading_corrected = correct_heading(in.mag, dt);
      if (heading_corrected) correction[2] = wrap(s_.heading_offset - before);
    }
    s_.q_out = compose(s_.q_ig);
    if (p_.bias_at_rest || p_.bias_in_motion) update_bias(dt, correction, heading_corrected);
    if (s_.rest) s_.flags |= kFlagRest;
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
    s_.q_head = Quat<T>(c, T(0), T(0), sn);
    s_.head_cos = c * c - sn * sn;
    s_.head_sin = T(2) * c * sn;
  }
  /// Turns delta by a step d. The steps are tiny (the gain times the
  /// innovation), so the half-angle rotation's sine and cosine come from
  /// their series instead of two library calls; an exact sin/cos every
  /// kHeadingResync steps keeps the rounding of the chained turns from
  /// adding up.
  void turn_heading(T d) {
    const T delta = wrap(s_.heading_offset + d);
    const T h = d / T(2);
    if (!(std::abs(h) < T(kSmallAngle)) || ++s_.heading_turns >= kHeadingResync) {
      s_.heading_turns = 0;
      set_heading(delta);
      return;
    }
    s_.heading_offset = delta;
    const T x = h * h;
    const T ch = T(1) - x * (T(1) / T(2) - x * (T(1) / T(24) - x / T(720)));
    const T sh = h * (T(1) - x * (T(1) / T(6) - x * (T(1) / T(120) - x / T(5040))));
    T c = s_.q_head[0] * ch - s_.q_head[3] * sh;
    T sn = s_.q_head[3] * ch + s_.q_head[0] * sh;
    if (c < T(0)) {  // the sign set_heading gives for delta in (-pi, pi]
      c = -c;
      sn = -sn;
    }
    s_.q_head = Quat<T>(c, T(0), T(0), sn);
    s_.head_cos = c * c - sn * sn;
    s_.head_sin = T(2) * c * sn;
  }

  /// [cos(a/2), sin(a/2) rv/a] for the rotation vector rv of angle a (a2 = a^2). One
  /// step's angle is small (below kSmallAngle = 0.05 rad up to 2,900 deg/s
  /// at 1 kHz and 290 deg/s at 100 Hz): there the series to x^3 in
  /// x = (a/2)^2 are exact to 4e-18, below double rounding; larger angles
  /// take the library's sin and cos.
  static Quat<T> small_rotation(const Vec3& rv, T a2) {
    if (!(a2 < T(4 * kSmallAngle * kSmallAngle))) return math::quat_from_rotation_vector<T>(rv);
    const T x = a2 / T(4);
    const T c = T(1) - x * (T(1) / T(2) - x * (T(1) / T(24) - x / T(720)));
    const T s = T(0.5) * (T(1) - x * (T(1) / T(6) - x * (T(1) / T(120) - x / T(5040))));
    return Quat<T>(c, s * rv[0], s * rv[1], s * rv[2]);
  }

  /// atan2(y, x) for the heading innovation, which is mostly a few degrees:
  /// for |y / x| < 0.1 with x > 0 the arctangent's series to z^15 (error
  /// below 1e-17); otherwise the library call.
  static T small_atan2(T y, T x) {
    if (!(x > T(0)) || !(std::abs(y) < T(0.1) * x)) return std::atan2(y, x);
    const T z = y / x, w = z * z;
    return z * (T(1) - w * (T(1) / T(3) -
                            w * (T(1) / T(5) -
                                 w * (T(1) / T(7) -
                                      w * (T(1) / T(9) -
                                           w * (T(1) / T(11) - w * (T(1) / T(13) - w / T(15))))))));
  }

  /// h (x) q for a turn h about a horizontal axis (h[3] = 0, as
  /// q_inclination): the product without the terms that are zero.
  static Quat<T> horizontal_times(const Quat<T>& h, const Quat<T>& q) {
    return Quat<T>(h[0] * q[0] - h[1] * q[1] - h[2] * q[2], h[0] * q[1] + h[1] * q[0] + h[2] * q[3],
                   h[0] * q[2] - h[1] * q[3] + h[2] * q[0],
                   h[0] * q[3] + h[1] * q[2] - h[2] * q[1]);
  }
  /// Sensor -> ENU from sensor -> I (q_inclination (x) q_gyro); q_heading
  /// turns about the vertical only (x = y = 0), so its product is shorter.
  Quat<T> compose(const Quat<T>& q_ig) const {
    const T c = s_.q_head[0], sn = s_.q_head[3];
    return renormalised(Quat<T>(c * q_ig[0] - sn * q_ig[3], c * q_ig[1] - sn * q_ig[2],
                                c * q_ig[2] + sn * q_ig[1], c * q_ig[3] + sn * q_ig[0]));
  }
  /// q / |q| for a q within rounding of unit length (a product of unit
  /// quaternions): one Newton step of 1 / sqrt(n2) from 1, (3 - n2) / 2,
  /// whose error is of order (n2 - 1)^2 (1e-30 for double's rounding, and
  /// it shrinks quadratically along a chain of steps); no square root or
  /// division. Anything far from unit length (never the filter's own
  /// products) takes the exact normalisation.
  static Quat<T> renormalised(const Quat<T>& q) {
    const T n2 = q.squaredNorm();
    if (!(std::abs(n2 - T(1)) < T(1e-4))) return math::quat_normalized(q);
    return q * (T(1.5) - T(0.5) * n2);
  }
  /// v from the sensor frame into the frame of the unit q (q (x) v (x) q*),
  /// as v + w t + u x t with t = 2 u x v: fewer operations than building
  /// the rotation matrix for one vector.
  static Vec3 rotated(const Quat<T>& q, const Vec3& v) {
    const T w = q[0], x = q[1], y = q[2], z = q[3];
    const T tx = T(2) * (y * v[2] - z * v[1]), ty = T(2) * (z * v[0] - x * v[2]),
            tz = T(2) * (x * v[1] - y * v[0]);
    return Vec3(v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz),
                v[2] + w * tz + (x * ty - y * tx));
  }

  void start(const ImuSample<T>& in, bool acc_ok, bool mag_ok, T dt) {
    if (!acc_ok) return;  // wait for a sample that gives the inclination
    // A first sample taken during a tap or a jolt would start the filter
    // tens of degrees off: wait (up to half a second) for one near 1 g.
    s_.start_wait += dt;
    if (std::abs(in.acc.norm() - T(math::kStandardGravity)) > T(0.1 * math::kStandardGravity) &&
        s_.start_wait < T(0.5))
      return;
    Quat<T> q = math::identity_quat<T>();
    if (p_.start_from_first_sample) {
      if (!(mag_ok && orientation_from_acc_mag(in.acc, in.mag, q))) orientation_from_acc(in.acc, q);
    }
    s_.q_gyro = q;
    s_.q_inc = math::identity_quat<T>();
    set_heading(T(0));
    const Vec3 a_g = math::rotate(s_.q_gyro, in.acc);
    s_.acc_lp1 = s_.acc_lp2 = a_g;
    s_.acc_bw = {a_g, Vec3::Zero()};
    s_.gyr_rest_lp = in.gyr;
    s_.acc_rest_lp = in.acc;
    s_.heading_set = p_.start_from_first_sample && mag_ok;
    s_.q_ig = s_.q_gyro;
    if (mag_ok) {
      measure_field(rotated(s_.q_ig, in.mag));
      if (!s_.seeded_reference) learn_reference();
      s_.since_mag = 0;
    }
    s_.q_out = compose(s_.q_gyro);  // q_inclination is the identity at the start
    s_.started = true;
  }

  /// Rest: gyro and accelerometer both stay close to their low-pass for
  /// rest_min_duration_s.
  void detect_rest(const ImuSample<T>& in, T dt) {
    const T a = a_rest_(dt);
    s_.gyr_rest_lp += a * (in.gyr - s_.gyr_rest_lp);
    s_.acc_rest_lp += a * (in.acc - s_.acc_rest_lp);
    const T tg2 = c_.rest_gyr_sq, ta2 = c_.rest_acc_sq;
    // Deviation from the low-pass alone would take a slow, smooth turn for
    // rest: the mean rate (bias removed) must be small as well.
    const bool still = (in.gyr - s_.gyr_rest_lp).squaredNorm() < tg2 &&
                       (s_.gyr_rest_lp - s_.bias).squaredNorm() < tg2 &&
                       (in.acc - s_.acc_rest_lp).squaredNorm() < ta2;
    s_.rest_duration = still ? s_.rest_duration + dt : T(0);
    s_.rest = s_.rest_duration >= c_.rest_min;
  }

  /// Turns q_inclination about a horizontal axis so that the low-passed
  /// specific force in the gyro frame points up. Returns the correction as an
  /// earth-frame rotation vector.
  Vec3 correct_inclination(const ImuSample<T>& in, T dt) {
    const Vec3& acc = in.acc;
    s_.inclination_correction = 0;
    if (c_.acc_reject > T(0) && std::abs(acc.norm() - T(math::kStandardGravity)) > c_.acc_reject)
      return Vec3::Zero();
    const Vec3 a_g = rotated(s_.q_gyro, acc);
    if (p_.acc_butterworth) {
      acc_bw_.update(s_.acc_bw, a_g, dt);
      s_.acc_lp2 = s_.acc_bw.y;
    } else {
      const T a = a_acc_(dt);
      s_.acc_lp1 += a * (a_g - s_.acc_lp1);
      s_.acc_lp2 += a * (s_.acc_lp1 - s_.acc_lp2);
    }
    if (p_.stance_update) [[unlikely]]
      pull_to_stance(in, a_g, dt);
    const Vec3& v = s_.acc_lp2;  // in G
    const T n = v.norm();
    if (!(n > T(1e-6))) return Vec3::Zero();
    // q_inclination is the shortest rotation taking v onto up, about
    // (v x up) = (v_y, -v_x, 0): q = normalise([|v| + v_z, v_y, -v_x, 0])
    // (the half-way vector), whose squared norm is 2 |v| (|v| + v_z): no
    // trigonometry, one square root and one division. It is recomputed from
    // v every step rather than corrected step by step: chained corrections
    // about ever-changing horizontal axes would add up to a turn about the
    // vertical (the geometric phase of the path), a heading drift under
    // strong shaking.
    const T w = n + v[2];
    if (w <= T(0.001) * n) return Vec3::Zero();  // upside-down lp: leave it to the next steps
    const T inv = T(1) / std::sqrt(T(2) * n * w);
    const T a0 = w * inv, a1 = v[1] * inv, a2 = -v[0] * inv;
    // This step's change q_new (x) q_inc*, both horizontal (z = 0): the
    // product without its zero terms.
    const T b0 = s_.q_inc[0], b1 = s_.q_inc[1], b2 = s_.q_inc[2];
    const T cw = a0 * b0 + a1 * b1 + a2 * b2;
    // Rotation vector of the (small) change: 2 asin(|qc_v|) ~ 2 |qc_v| to
    // third order, far inside the noise for one step; the sign of cw picks
    // the shorter way.
    const T two = cw < T(0) ? T(-2) : T(2);
    const T rx = two * (a1 * b0 - a0 * b1), ry = two * (a2 * b0 - a0 * b2),
            rz = two * (a2 * b1 - a1 * b2);
    s_.q_inc = Quat<T>(a0, a1, a2, T(0));
    s_.inclination_correction = std::sqrt(rx * rx + ry * ry + rz * rz);
    // Express in ENU (the heading factor turns I about the vertical).
    return Vec3(s_.head_cos * rx - s_.head_sin * ry, s_.head_sin * rx + s_.head_cos * ry, T(0));
  }

  /// Stance-phase gravity update (RobustParams::stance_update): while the
  /// rate and the specific-force norm have been within the stance
  /// thresholds for stance_min_duration_s, the low-passed specific force
  /// moves toward this sample's specific force a_g in G with stance_tau.
  /// Kept out of line: off, it costs the node's update one branch.
  [[gnu::noinline]] void pull_to_stance(const ImuSample<T>& in, const Vec3& a_g, T dt) {
    const T a2 = in.acc.squaredNorm();
    const bool still = (in.gyr - s_.bias).squaredNorm() < c_.stance_gyr_sq &&
                       a2 > c_.stance_acc_lo_sq && a2 < c_.stance_acc_hi_sq;
    s_.stance_duration = still ? s_.stance_duration + dt : T(0);
    if (!(s_.stance_duration >= c_.stance_min)) return;
    // y moves, its rate does not: the Butterworth's rate state carries the
    // low-pass's periodic response to the stride's large accelerations, which
    // a foot still for milliseconds has not cancelled (zeroing it, as a
    // sensor at rest for long would have it, left a simulated straight run's
    // foot at 2.3 deg of inclination error instead of 1.3 without the
    // update). The two-stage variant keeps lp1 - lp2 likewise.
    const T k = a_stance_(dt);
    const Vec3 step = k * (a_g - s_.acc_lp2);
    s_.acc_lp2 += step;
    if (p_.acc_butterworth) {
      s_.acc_bw.y = s_.acc_lp2;
    } else {
      s_.acc_lp1 += step;
    }
  }

  /// Norm and dip of a field m_i in I (the earth frame up to heading).
  /// Returns the horizontal magnitude.
  T measure_field(const Vec3& m_i) {
    const T h2 = m_i[0] * m_i[0] + m_i[1] * m_i[1];
    const T h = std::sqrt(h2);
    s_.mag_norm = std::sqrt(h2 + m_i[2] * m_i[2]);  // > 0: the input gate checked it
    const T inv = T(1) / s_.mag_norm;
    s_.mag_dip_cos = h * inv;
    s_.mag_dip_sin = m_i[2] * inv;
    return h;
  }
  /// kFlagMagDisturbedNorm / Dip when the last sample's field is off a
  /// (reference or candidate) norm and dip by more than the thresholds. Both
  /// dips lie within +-90 deg, so their difference is within +-180 deg,
  /// where |difference| > threshold is cos(difference) < cos(threshold):
  /// the cosine of the difference is a dot product, no arctangent.
  std::uint32_t field_deviation(T norm, T dip_cos, T dip_sin) const {
    std::uint32_t r = 0;
    if (std::abs(s_.mag_norm - norm) > c_.norm_th * norm) r |= kFlagMagDisturbedNorm;
    if (s_.mag_dip_cos * dip_cos + s_.mag_dip_sin * dip_sin < c_.dip_cos_th)
      r |= kFlagMagDisturbedDip;
    return r;
  }
  /// A (reference or candidate) norm and dip low-passed toward the last
  /// sample. The dip's sine is low-passed (for the small differences a
  /// reference follows, the same as low-passing the angle to first order)
  /// and its cosine follows from it.
  void follow_field(T a, T& norm, T& dip_cos, T& dip_sin) const {
    norm += a * (s_.mag_norm - norm);
    dip_sin += a * (s_.mag_dip_sin - dip_sin);
    dip_cos = std::sqrt(std::max(T(0), T(1) - dip_sin * dip_sin));
  }
  void learn_reference() {
    s_.mag_ref_norm = s_.mag_norm;
    s_.mag_ref_dip_cos = s_.mag_dip_cos;
    s_.mag_ref_dip_sin = s_.mag_dip_sin;
    s_.mag_ref_valid = true;
  }

  /// Heading correction about the vertical, with disturbance checks. Returns
  /// whether the heading offset was corrected.
  ///
  /// The field expressed in I does not turn with the sensor (I is the earth
  /// frame up to the heading offset), so the samples of kHeadingStep of time
  /// (0.02 s) are averaged there and the checks and the correction run once
  /// on their mean: 50 corrections per second at any magnetometer rate,
  /// against a heading time constant of seconds and disturbance timers of
  /// a second and more. The samples in between report the last step's
  /// verdict in the flags.
  ///
  /// Near a disturbance the steps run per sample, as the decisions must not
  /// lag: while the field is judged disturbed, and for a sample whose norm
  /// (the same in every frame, so checked before any rotation) is off the
  /// reference by more than half the norm threshold; the samples averaged
  /// so far are then dropped (at most kHeadingStep of an undisturbed field).
  bool correct_heading(const Vec3& mag, T dt) {
    const T n2 = mag.squaredNorm(), r2 = s_.mag_ref_norm * s_.mag_ref_norm;
    const bool near = s_.mag_disturbed || std::abs(n2 - r2) > c_.norm_th * r2;
    if (near) {
      s_.mag_sum.setZero();
      s_.mag_count = 0;
    }
    s_.mag_sum += rotated(s_.q_ig, mag);
    ++s_.mag_count;
    if (!near && s_.heading_set && s_.since_mag + T(0.5) * dt < T(kHeadingStep)) {
      s_.flags |= s_.mag_flags;
      return false;
    }
    const Vec3 m_i = s_.mag_sum / T(s_.mag_count);
    s_.mag_sum.setZero();
    s_.mag_count = 0;
    const T dt_mag = s_.since_mag;
    s_.since_mag = 0;
    const std::uint32_t before = s_.flags;
    const bool corrected = heading_step(m_i, dt_mag);
    s_.mag_flags = s_.flags & ~before;
    return corrected;
  }

  /// One heading step on the mean field m_i in I, dt_mag after the last.
  bool heading_step(const Vec3& m_i, T dt_mag) {
    const T h = measure_field(m_i);
    if (!(h > T(1e-6) * s_.mag_norm)) return false;  // field vertical: no azimuth
    if (!s_.mag_ref_valid) learn_reference();
    // The field's azimuth (clockwise from I's y) minus delta, from the
    // horizontal field turned back by delta.
    s_.heading_innovation = small_atan2(m_i[0] * s_.head_cos - m_i[1] * s_.head_sin,
                                        m_i[1] * s_.head_cos + m_i[0] * s_.head_sin);
    std::uint32_t reasons = 0;
    const bool learning = !s_.seeded_reference && s_.since_start < c_.learn_s;
    if (learning) {
      // The dip is only as good as the inclination, which is still settling
      // right after the start: learn the reference quickly, reject nothing.
      follow_field(a_learn_(dt_mag), s_.mag_ref_norm, s_.mag_ref_dip_cos, s_.mag_ref_dip_sin);
    } else if (p_.mag_rejection) {
      reasons = field_deviation(s_.mag_ref_norm, s_.mag_ref_dip_cos, s_.mag_ref_dip_sin);
      if (s_.heading_set && c_.innov_th > T(0) && std::abs(s_.heading_innovation) > c_.innov_th)
        reasons |= kFlagMagDisturbedInnovation;
    }
    s_.mag_reject_reasons = reasons;

    if (reasons != 0) {
      s_.mag_disturbed = true;
      s_.mag_disturbed_duration += dt_mag;
      s_.mag_undisturbed_duration = 0;
      track_candidate(dt_mag);
      if (s_.mag_disturbed_duration >= c_.max_rejection && s_.cand_valid &&
          field_deviation(s_.cand_norm, s_.cand_dip_cos, s_.cand_dip_sin) == 0) {
        // The field has changed for good (a new room, a magnet that stays):
        // take it as the reference and converge quickly.
        s_.mag_ref_norm = s_.cand_norm;
        s_.mag_ref_dip_cos = s_.cand_dip_cos;
        s_.mag_ref_dip_sin = s_.cand_dip_sin;
        s_.mag_disturbed = false;
        s_.mag_disturbed_duration = 0;
        s_.fast_left = c_.fast_duration;
      } else {
        s_.flags |= kFlagMagRejected | reasons;
        return false;
      }
    } else {
      s_.cand_valid = false;
      if (s_.mag_disturbed) {
        s_.mag_undisturbed_duration += dt_mag;
        if (s_.mag_undisturbed_duration < c_.min_undisturbed) {
          s_.flags |= kFlagMagRejected;
          return false;
        }
        s_.mag_disturbed = false;
        if (s_.mag_disturbed_duration > c_.fast_duration) s_.fast_left = c_.fast_duration;
        s_.mag_disturbed_duration = 0;
      }
      // The reference follows the accepted field slowly (indoor fields vary
      // with position).
      follow_field(a_ref_(dt_mag), s_.mag_ref_norm, s_.mag_ref_dip_cos, s_.mag_ref_dip_sin);
    }

    if (!s_.heading_set) {
      set_heading(std::atan2(m_i[0], m_i[1]));
      s_.heading_set = true;
    } else {
      const T k = s_.fast_left > 0 ? a_heading_fast_(dt_mag) : heading_gain(dt_mag);
      s_.fast_left -= dt_mag;
      turn_heading(k * s_.heading_innovation);
    }
    s_.flags |= kFlagMagUsed;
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
      // The dip difference as an angle (this optional term only).
      const T dd =
          std::atan2(s_.mag_dip_sin * s_.mag_ref_dip_cos - s_.mag_dip_cos * s_.mag_ref_dip_sin,
                     s_.mag_dip_cos * s_.mag_ref_dip_cos + s_.mag_dip_sin * s_.mag_ref_dip_sin) /
          c_.conf_dip;
      x += dd * dd;
    }
    // 1 - exp(-dt / (tau x)); dt << tau, so the first-order term is exact to
    // well below the noise and costs no exp per sample.
    const T r = dt_mag / (c_.tau_mag * x);
    return r * (T(1) - T(0.5) * r);
  }

  void track_candidate(T dt_mag) {
    if (!s_.cand_valid) {
      s_.cand_norm = s_.mag_norm;
      s_.cand_dip_cos = s_.mag_dip_cos;
      s_.cand_dip_sin = s_.mag_dip_sin;
      s_.cand_valid = true;
      return;
    }
    follow_field(a_candidate_(dt_mag), s_.cand_norm, s_.cand_dip_cos, s_.cand_dip_sin);
  }

  /// Kalman update of the gyro bias. correction: this step's earth-frame
  /// correction (rad); its z part is meaningful only if heading_corrected.
  void update_bias(T dt, const Vec3& correction, bool heading_corrected) {
    const T bmax = c_.bias_max;
    // The bias changes over minutes and is read off corrections low-passed
    // over bias_tau_lp (1.5 s): everything but summing this step's
    // correction runs once per kBiasStep of time (0.1 s), the same work per
    // second at 100 Hz and at 1 kHz. The sum over the block divided by the
    // block's duration is the mean correction rate.
    s_.corr_sum[0] += correction[0];
    s_.corr_sum[1] += correction[1];
    if (heading_corrected) {
      s_.corr_sum[2] += correction[2];
      s_.corr_heading = true;
    }
    s_.bias_elapsed += dt;
    // A block ends at the sample nearest kBiasStep (round(kBiasStep / dt)
    // samples on a steady clock).
    if (s_.bias_elapsed + T(0.5) * dt < T(kBiasStep)) return;
    const T dtk = s_.bias_elapsed;
    s_.bias_elapsed = 0;
    const Vec3 rate = s_.corr_sum / dtk;
    const bool heading_rate = s_.corr_heading;
    s_.corr_sum.setZero();
    s_.corr_heading = false;

    // Sensor -> ENU: the heading turn applied to the rows of sensor -> I.
    const Mat3 r_ig = math::rotation_matrix(s_.q_ig);
    Mat3 r_now;
    r_now.row(0) = s_.head_cos * r_ig.row(0) - s_.head_sin * r_ig.row(1);
    r_now.row(1) = s_.head_sin * r_ig.row(0) + s_.head_cos * r_ig.row(1);
    r_now.row(2) = r_ig.row(2);
    // What the inclination corrections cancel is not the drift r e itself
    // but the drift seen through the specific-force low-pass in G: a bias
    // e turns G at r e, the low-passed gravity in G follows that turn
    // through the low-pass, and q_inclination follows the low-passed
    // gravity. So the inclination rows regress on the rotation passed
    // through the same low-pass, as VQF does (Laidig and Seel 2023, cited
    // above). Without it, while the sensor turns faster than the
    // low-pass follows (a turn in tau_acc), the corrections lag the
    // rotation by up to half a turn and a motion bias estimate runs the
    // wrong way. Here at the bias step's rate: the low-pass passes almost
    // nothing above 1 Hz, far below that rate's 5 Hz Nyquist frequency.
    // (The two-stage variant of the low-pass keeps the plain rotation.)
    Mat3 r_inc = r_now;
    if (p_.acc_butterworth) {
      if (!s_.r_acc_set) {
        for (int c = 0; c < 3; ++c) s_.r_acc[c] = {r_now.col(c), Vec3::Zero()};
        s_.r_acc_set = true;
      }
      // The block's duration to 0.1 ms (0.1 % of it): the step changes by
      // nanoseconds from block to block with rounded timestamps, which would
      // recompute the coefficients every block; a 0.1 ms error per block
      // shifts the 3 s low-pass by far less than its noise.
      const T dtq = std::round(dtk * T(1e4)) * T(1e-4);
      for (int c = 0; c < 3; ++c) {
        r_bw_.update(s_.r_acc[c], r_now.col(c), dtq);
        r_inc.col(c) = s_.r_acc[c].y;
      }
    }
    // Low-pass the correction rate and the rotation with the same filter, so
    // that the two stay consistent. The heading row follows the
    // magnetometer's time constant instead, so it keeps the plain rotation.
    const T a = a_bias_(dtk);
    s_.corr_lp[0] += a * (rate[0] - s_.corr_lp[0]);
    s_.corr_lp[1] += a * (rate[1] - s_.corr_lp[1]);
    if (heading_rate) s_.corr_lp[2] += a * (rate[2] - s_.corr_lp[2]);
    s_.r_lp.template topRows<2>() +=
        a * (r_inc.template topRows<2>() - s_.r_lp.template topRows<2>());
    s_.r_lp.row(2) += a * (r_now.row(2) - s_.r_lp.row(2));
    if (c_.rate_ref_sq > T(0)) {
      s_.rate_sq_lp += a * (s_.rate_sq / dtk - s_.rate_sq_lp);
      s_.rate_sq = 0;
    }
    if (s_.rest) s_.corr_lp.setZero();  // at rest the corrections say nothing new

    // Predict: the true bias wanders (random walk).
    s_.bias_p.diagonal().array() += c_.drift_sq * dtk;
    s_.bias_p.diagonal() = s_.bias_p.diagonal().cwiseMin(c_.sigma0_sq);

    if (s_.rest && p_.bias_at_rest) {
      // z = low-passed gyro = b + noise; H = I. R = density^2 / dt keeps the
      // information per second independent of the rate.
      const Mat3 s = s_.bias_p + Mat3::Identity() * (c_.rest_noise_sq / dtk);
      const Mat3 k = s_.bias_p * s.inverse();
      s_.bias += k * (s_.gyr_rest_lp - s_.bias);
      s_.bias_p = (Mat3::Identity() - k) * s_.bias_p;
    } else if (!s_.rest && p_.bias_in_motion &&
               s_.corr_lp.template head<2>().squaredNorm() < T(4) * bmax * bmax) {
      // (A correction far faster than any plausible bias is the filter
      // converging from a wrong start, not gyro bias.)
      // A residual bias e drifts the gyro frame at r e in ENU; the
      // corrections cancel it: -corr_lp = r_lp e. Heading rows count only
      // while the magnetometer is in use.
      // The measurement's noise grows with the rotation rate (gyro scale and
      // misalignment errors drift the gyro frame like a bias would).
      const T rate_scale = c_.rate_ref_sq > T(0) ? T(1) + s_.rate_sq_lp / c_.rate_ref_sq : T(1);
      Vec3 rdiag = Vec3::Constant(c_.motion_noise_sq / dtk * rate_scale);
      if (!p_.bias_motion_heading || !p_.use_magnetometer || s_.mag_disturbed || !s_.heading_set)
        rdiag[2] = T(1e12);
      const Mat3 s = s_.r_lp * s_.bias_p * s_.r_lp.transpose() + Mat3(rdiag.asDiagonal());
      const Mat3 k = s_.bias_p * s_.r_lp.transpose() * s.inverse();
      s_.bias += k * (-s_.corr_lp);
      s_.bias_p = (Mat3::Identity() - k * s_.r_lp) * s_.bias_p;
    }
    s_.bias = s_.bias.cwiseMax(-bmax).cwiseMin(bmax);
    s_.bias_sigma = s_.bias_p.diagonal().cwiseSqrt();
  }

  /// The parameters the update needs, in T and in SI units (radians), so
  /// that a float build does no double arithmetic per sample.
  struct Constants {
    T sigma0_sq, drift_sq, rest_noise_sq, motion_noise_sq, bias_max;
    T rest_gyr_sq, rest_acc_sq, rest_min, acc_reject;
    T learn_s, norm_th, dip_cos_th, innov_th, max_rejection, min_undisturbed, fast_duration;
    T tau_mag, conf_norm, conf_dip;
    T rate_ref_sq = 0;
    T stance_gyr_sq = 0, stance_acc_lo_sq = 0, stance_acc_hi_sq = 0, stance_min = 0;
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
            T(std::cos(std::min(p.mag_dip_threshold_deg, 180.0) * kPi / 180.0)),
            deg(p.mag_innovation_threshold_deg),
            T(p.mag_max_rejection_s),
            T(p.mag_min_undisturbed_s),
            T(p.mag_fast_duration_s),
            T(p.tau_mag),
            T(p.mag_confidence_norm),
            deg(p.mag_confidence_dip_deg),
            sq(deg(p.bias_motion_rate_dps)),
            sq(deg(p.stance_gyr_threshold_dps)),
            sq(T(std::max(0.0, math::kStandardGravity - p.stance_acc_threshold))),
            sq(T(math::kStandardGravity + p.stance_acc_threshold)),
            T(p.stance_min_duration_s)};
  }

  RobustParams p_;
  Constants c_;
  InputGate<T> gate_;  // its limits; its state is s_.gate
  RobustState<T> s_;
  static constexpr double kBiasStep = 0.1;      // s: one bias step per this much time
  static constexpr double kHeadingStep = 0.02;  // s: one heading step per this much time
  static constexpr double kSmallAngle = 0.05;   // rad: below it, series instead of sin/cos
  static constexpr std::uint32_t kHeadingResync = 1024;
  detail::LowPassCoefficient<T> a_acc_, a_rest_, a_bias_, a_ref_, a_learn_, a_heading_,
      a_heading_fast_, a_candidate_, a_stance_;
  detail::ButterworthLowPass<T> acc_bw_;
  detail::ButterworthLowPass<T> r_bw_;  // acc_bw_'s filter at the bias step's rate
};

}  // namespace mimu::fusion
