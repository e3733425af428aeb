// The paper's two quaternion EKFs (section 4.3, Eq. 8-22).
//
// State: the orientation quaternion only (gyro bias comes from a static test
// before use, section 4.2). Each step:
//   predict   q~ = q (x) q_delta(omega_bar dt)                       (Eq. 8)
//             P~ = F P F^T + Q                                         (Eq. 9)
//   correct   with the accelerometer (Eq. 11, 14-17) and the magnetometer
//             (Eq. 11-form reference, or Eq. 18), each against the same
//             prediction,
//   fuse      P = (Pa^-1 + Pm^-1)^-1, x = P (Pa^-1 xa + Pm^-1 xm)    (Eq. 21-22)
//   renormalise.
// EKF#1 keeps Q, R^a and R^m constant. EKF#2 adapts Q with |omega_bar|
// (Eq. 10), R^a with the accelerometer norm during initialisation (Eq. 12) and
// with the residual afterwards (Eq. 13), and after initialisation replaces the
// magnetometer model with Eq. 18, whose R^m follows the residual at low rates
// (Eq. 19) and the change of magnetic inclination at high rates (Eq. 20).
//
// Conventions (docs/architecture.md, README "Conventions"): q rotates sensor vectors into ENU, so
// the predicted gravity of Eq. 11 is g_p = C(q)^T [0 0 1] in the sensor frame. Eq. 17 is (I - K H)
// P. Eq. 18 is used in its equivalent state-dependent form h(q) = C(q)^T m_ref with m_ref =
// C(q_prev) m_prev, so that its Jacobian is the usual one. Eq. 21-22 are evaluated in information
// form,
//   P^-1 = n P~^-1 + sum_i H_i^T R_i^-1 H_i,  x = x~ + P sum_i H_i^T R_i^-1 y_i,
// with n the number of measurements fused this step (the algebra of Eq. 21-22
// with Pa, Pm from Eq. 17): two 4x4 inverses instead of two 3x3 and three 4x4.
#pragma once

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/initial_orientation.hpp"
#include "mimu/math/units.hpp"

namespace mimu::fusion {

/// variance + scale * max(x - threshold, 0): the one shape of every adaptive
/// covariance in the paper (Eq. 10, 12, 13, 19, 20).
struct AdaptiveVariance {
  double variance = 1e-3;
  double scale = 0.0;
  double threshold = 0.0;

  template <typename T>
  T operator()(T x) const {
    return T(variance) + T(scale) * std::max(x - T(threshold), T(0));
  }
};

/// Parameters of EKF#1 (constant covariances). Units: Q per step on quaternion
/// components; R on unit-vector components. Defaults: `mimu tune --filter ekf1`
/// on the BROAD tuning split (config/ekf1_tuned.json; README "Accuracy").
struct Ekf1Params {
  double q_variance = 6.224829862324845e-06;    // Q = q_variance I
  double ra_variance = 0.06363961030678929;     // R^a = ra_variance I
  double rm_variance = 0.11490485194281398;     // R^m = rm_variance I
  double p0 = 3.125e-06;                        // P0 = p0 I
  double init_duration_s = 0.7711054127039704;  // m_avg (and g_avg) averaged over this period
  bool start_from_first_sample = true;          // false: the paper's identity start
};

/// Parameters of EKF#2 (adaptive covariances). Defaults: `mimu tune --filter
/// ekf2` on the BROAD tuning split (config/ekf2_tuned.json; README "Accuracy").
struct Ekf2Params {
  AdaptiveVariance q{6.727171322029716e-06, 2.0749432874416146e-05,
                     4.149886574883231};       // Eq. 10, x = |omega_bar| (rad/s)
  AdaptiveVariance ra_init{0.0064, 1.0, 0.2};  // Eq. 12, x = | |a| - g_avg | (m/s^2)
  AdaptiveVariance ra{0.06877530324035033, 2.1022410381342866,
                      0.18340080864093428};  // Eq. 13, x = |y_a|
  AdaptiveVariance rm_init{0.0001, 0.5,
                           2.0};  // Eq. 12 for the magnetometer, x = | |m| - m_avg | (uT)
  AdaptiveVariance rm_residual{0.0022097086912079606, 348.9624744528826,
                               0.018340080864093423};  // Eq. 19, x = |y_m|
  AdaptiveVariance rm_inclination{0.019277635317599247, 200.00000000000017,
                                  0.4585020216023356};  // Eq. 20, x = |d theta_incl| (rad)
  double rm_limit = 1.189207115002721;                  // Eq. 19 while |omega_bar| <= limit (rad/s)
  double p0 = 4.8828125e-08;
  double init_duration_s = 1.6817928305074292;
  bool start_from_first_sample = true;
};

/// Which magnetometer model a step used.
enum class MagModel : std::uint8_t { kNone, kReference, kResidual, kInclination };

inline const char* mag_model_name(MagModel m) {
  switch (m) {
    case MagModel::kReference:
      return "reference";
    case MagModel::kResidual:
      return "residual";
    case MagModel::kInclination:
      return "inclination";
    case MagModel::kNone:
      break;
  }
  return "none";
}

/// What one update did, for plots and diagnostics (x-io Fusion style).
template <typename T>
struct EkfInternalState {
  T omega_bar_norm = 0;      // |omega_bar| (rad/s)
  T q_variance = 0;          // Q_ii this step (Eq. 10 or constant)
  T ra_variance = 0;         // R^a_ii this step (Eq. 12/13 or constant)
  T rm_variance = 0;         // R^m_ii this step (Eq. 12, 19, 20 or constant)
  T acc_residual_norm = 0;   // |y_a|
  T mag_residual_norm = 0;   // |y_m|
  T inclination = 0;         // theta_incl (rad), angle between g_p and m
  T inclination_change = 0;  // |theta_k - theta_{k-1}| (rad)
  bool initialising = true;
  bool acc_used = false;
  bool mag_used = false;
  MagModel mag_model = MagModel::kNone;
};

namespace detail {

/// The machinery both EKFs share: prediction, measurement terms, fusion.
template <typename T>
class QuaternionEkfCore {
 public:
  using Mat4 = math::Mat4<T>;
  using H3x4 = Eigen::Matrix<T, 3, 4>;

  /// Eq. 8-9 from the estimate q with covariance p (the filter's state);
  /// omega_bar = (omega_k + omega_{k-1}) / 2 is the caller's.
  void predict(const Quat<T>& q, const Mat4& p, const Vec3<T>& omega_bar, T dt, T q_var) {
    q_delta_ = math::quat_from_rotation_vector<T>(omega_bar * dt);
    const Mat4 f = math::quat_right_matrix(q_delta_);  // d(q (x) q_delta)/dq
    q_pred_ = math::quat_multiply(q, q_delta_);
    p_pred_ = f * p * f.transpose();
    p_pred_.diagonal().array() += q_var;
    info_.setZero();
    rhs_.setZero();
    n_meas_ = 0;
  }

  const Quat<T>& q_pred() const { return q_pred_; }
  const Quat<T>& q_delta() const { return q_delta_; }

  /// Predicted sensor-frame direction of an earth-frame unit vector, and H.
  Vec3<T> predict_direction(const Vec3<T>& ref_earth, H3x4& h) const {
    h = math::rotate_inverse_jacobian(q_pred_, ref_earth);
    return math::rotate_inverse(q_pred_, ref_earth);
  }

  /// Adds one vector measurement with residual y, Jacobian H and R = r I.
  void add_measurement(const Vec3<T>& y, const H3x4& h, T r) {
    const T r_inv = T(1) / r;
    info_.noalias() += r_inv * (h.transpose() * h);
    rhs_.noalias() += r_inv * (h.transpose() * y);
    ++n_meas_;
  }

  /// Eq. 21-22 (information form) and renormalisation. With I_m the summed
  /// measurement information, P = (n P~^-1 + I_m)^-1 = (n I + P~ I_m)^-1 P~:
  /// one 4x4 inverse per step instead of two. Writes the new estimate and
  /// covariance into q and p.
  void fuse(Quat<T>& q, Mat4& p) const {
    if (n_meas_ == 0) {
      q = math::quat_normalized(q_pred_);
      p = p_pred_;
      return;
    }
    Mat4 a = p_pred_ * info_;
    a.diagonal().array() += T(n_meas_);
    p = a.inverse() * p_pred_;
    p = T(0.5) * (p + p.transpose());
    q = math::quat_normalized(Quat<T>(q_pred_ + p * rhs_));
  }

 private:
  // Scratch of one step; the estimate and its covariance are the filter's.
  Quat<T> q_pred_ = math::identity_quat<T>();
  Quat<T> q_delta_ = math::identity_quat<T>();
  Mat4 p_pred_ = Mat4::Identity();
  Mat4 info_ = Mat4::Zero();
  Quat<T> rhs_ = Quat<T>::Zero();
  int n_meas_ = 0;
};

/// The paper's magnetic reference: [sqrt(mx^2 + my^2), 0, mz] in its
/// north-first frame, i.e. [0, sqrt(mx^2 + my^2), mz] in ENU, normalised.
template <typename T>
Vec3<T> north_reference(const Vec3<T>& m_earth) {
  const Vec3<T> r(T(0), std::hypot(m_earth[0], m_earth[1]), m_earth[2]);
  const T n = r.norm();
  return n > T(0) ? Vec3<T>(r / n) : Vec3<T>(T(0), T(1), T(0));
}

/// Shared bookkeeping of the initialisation period: running means of |a|, |m|
/// and of m_hat . a_hat. The paper builds m_n = [sqrt(mx^2 + my^2), 0, mz]
/// from the sensor-frame m_avg, which is the earth-frame reference only when
/// the node starts level; the mean of m_hat . a_hat (the sine of the dip) is
/// the same reference for any starting attitude, and does not depend on the
/// estimate that is still converging.
template <typename T>
struct InitAverages {
  T elapsed = 0;
  T g_sum = 0;
  int g_count = 0;
  T m_norm_sum = 0;
  T up_dot_sum = 0;  // sum of m_hat . a_hat
  int m_count = 0;

  T g_avg() const { return g_count > 0 ? g_sum / T(g_count) : T(math::kStandardGravity); }
  T m_norm_avg() const { return m_count > 0 ? m_norm_sum / T(m_count) : T(0); }
  void add_mag(const Vec3<T>& mag, const Vec3<T>& m_hat, const Vec3<T>& acc) {
    m_norm_sum += mag.norm();
    up_dot_sum += m_hat.dot(acc.normalized());
    ++m_count;
  }
  /// m_n in ENU: horizontal part on north, vertical part from the mean dip.
  Vec3<T> reference() const {
    const T up = m_count > 0 ? std::clamp(up_dot_sum / T(m_count), T(-1), T(1)) : T(0);
    return Vec3<T>(T(0), std::sqrt(std::max(T(0), T(1) - up * up)), up);
  }
};

}  // namespace detail

/// Everything of EKF#1 / EKF#2 that changes while it runs.
template <typename T>
struct EkfState {
  typename InputGate<T>::State gate;
  Quat<T> q = math::identity_quat<T>();                // sensor -> ENU
  math::Mat4<T> p = math::Mat4<T>::Identity();         // covariance of q
  detail::InitAverages<T> init;                        // the initialisation period's means
  EkfInternalState<T> internal;                        // what the last update did
  Vec3<T> prev_gyr = Vec3<T>::Zero();                  // omega_{k-1}
  Vec3<T> prev_mag_earth = Vec3<T>(T(0), T(1), T(0));  // m_{k-1} in ENU (Eq. 18)
  T prev_inclination = 0;                              // theta_{k-1} (Eq. 20)
  bool have_prev_mag = false;
  bool started = false;
  std::uint32_t flags = 0;
};

/// Common driver of EKF#1 and EKF#2: input checks, start, the init period.
/// Derived filters supply the covariances and the magnetometer model.
template <typename T, typename Derived, typename Params>
class PaperEkfBase : public OrientationFilter<T> {
 public:
  explicit PaperEkfBase(Params p) : p_(p) { reset(); }

  void reset() override {
    st_ = {};
    st_.p = math::Mat4<T>::Identity() * T(p_.p0);
  }
  bool initialised() const override { return st_.started; }
  Quat<T> quaternion() const override { return st_.q; }
  std::uint32_t flags() const override { return st_.flags; }

  const Params& params() const { return p_; }
  /// The whole running state, to save a run and restore it with set_state().
  const EkfState<T>& state() const { return st_; }
  void set_state(const EkfState<T>& st) { st_ = st; }
  const math::Mat4<T>& covariance() const { return st_.p; }

  void visit_internal_states(StateVisitor<T>& v) const override {
    const EkfInternalState<T>& s = st_.internal;
    v.scalar("omega_bar_norm", s.omega_bar_norm);  // rad/s
    v.scalar("q_variance", s.q_variance);
    v.scalar("ra_variance", s.ra_variance);
    v.scalar("rm_variance", s.rm_variance);
    v.scalar("acc_residual_norm", s.acc_residual_norm);
    v.scalar("mag_residual_norm", s.mag_residual_norm);
    v.scalar("inclination_rad", s.inclination);
    v.scalar("inclination_change_rad", s.inclination_change);
    v.flag("initialising", s.initialising);
    v.flag("acc_used", s.acc_used);
    v.flag("mag_used", s.mag_used);
    v.label("mag_model", mag_model_name(s.mag_model));
    v.matrix("covariance", st_.p.data(), 4, 4);
  }
  bool initialising() const { return st_.init.elapsed < T(p_.init_duration_s); }

  void update(const ImuSample<T>& s) override {
    const auto g = gate_.check(s, st_.gate);
    st_.flags = g.flags;
    if (!g.use_gyr) return;
    if (!st_.started) {
      start(s, g);
      return;
    }
    const bool init_phase = initialising();
    st_.internal.initialising = init_phase;
    if (init_phase) st_.flags |= kFlagInitialising;

    const Vec3<T> omega_bar = T(0.5) * (s.gyr + st_.prev_gyr);  // Eq. 8's mean rate
    st_.prev_gyr = s.gyr;
    const T w_norm = omega_bar.norm();
    st_.internal.omega_bar_norm = w_norm;
    st_.internal.q_variance = derived().process_variance(w_norm);
    core_.predict(st_.q, st_.p, omega_bar, g.dt, st_.internal.q_variance);

    // Accelerometer (Eq. 11-17): unit gravity against its prediction.
    Vec3<T> g_pred_dir;  // Eq. 11's g_p, unit length
    st_.internal.acc_used = false;
    if (g.use_acc) {
      const T a_norm = s.acc.norm();
      const Vec3<T> a_hat = s.acc / a_norm;
      typename detail::QuaternionEkfCore<T>::H3x4 h;
      g_pred_dir = core_.predict_direction(Vec3<T>(T(0), T(0), T(1)), h);
      const Vec3<T> y = a_hat - g_pred_dir;
      st_.internal.acc_residual_norm = y.norm();
      st_.internal.ra_variance = derived().acc_variance(init_phase, a_norm, st_.init.g_avg(),
                                                        st_.internal.acc_residual_norm);
      core_.add_measurement(y, h, st_.internal.ra_variance);
      st_.internal.acc_used = true;
      st_.flags |= kFlagAccUsed;
      if (init_phase) {
        st_.init.g_sum += a_norm;
        ++st_.init.g_count;
      }
    } else {
      g_pred_dir = math::rotate_inverse(core_.q_pred(), Vec3<T>(T(0), T(0), T(1)));
    }

    // Magnetometer.
    st_.internal.mag_used = false;
    st_.internal.mag_model = MagModel::kNone;
    Vec3<T> m_hat = Vec3<T>::Zero();
    if (g.use_mag) {
      const T m_norm = s.mag.norm();
      m_hat = s.mag / m_norm;
      // Eq. 20's inclination; only EKF#2 needs it (acos is a tenth of a step).
      const T incl = Derived::kUsesInclination
                         ? std::acos(std::clamp(g_pred_dir.dot(m_hat), T(-1), T(1)))
                         : T(0);
      st_.internal.inclination = incl;
      st_.internal.inclination_change =
          st_.have_prev_mag ? std::abs(incl - st_.prev_inclination) : T(0);
      st_.prev_inclination = incl;
      typename detail::QuaternionEkfCore<T>::H3x4 h;
      Vec3<T> ref;
      if (init_phase) {
        // Reference from the averaged field (paper: m_n from m_avg).
        if (g.use_acc) st_.init.add_mag(s.mag, m_hat, s.acc);
        ref = st_.init.reference();
        st_.internal.mag_model = MagModel::kReference;
        st_.internal.rm_variance = derived().mag_init_variance(m_norm, st_.init.m_norm_avg());
      } else {
        ref = derived().mag_reference(st_.prev_mag_earth, st_.internal);
        st_.internal.rm_variance = T(0);
      }
      const Vec3<T> y = m_hat - core_.predict_direction(ref, h);
      st_.internal.mag_residual_norm = y.norm();
      if (!init_phase)
        st_.internal.rm_variance =
            derived().mag_variance(w_norm, st_.internal.mag_residual_norm, st_.internal);
      core_.add_measurement(y, h, st_.internal.rm_variance);
      st_.internal.mag_used = true;
      st_.flags |= kFlagMagUsed;
    }

    core_.fuse(st_.q, st_.p);
    if (g.use_mag) {
      // m_{k-1} for the next step, in the earth frame by the new estimate.
      st_.prev_mag_earth = math::rotate(st_.q, m_hat);
      st_.have_prev_mag = true;
    }
    st_.init.elapsed += g.dt;
  }

 protected:
  Derived& derived() { return static_cast<Derived&>(*this); }
  Params p_;

 private:
  void start(const ImuSample<T>& s, const typename InputGate<T>::Result& g) {
    st_.started = true;
    st_.prev_gyr = s.gyr;
    Quat<T> q = math::identity_quat<T>();
    if (p_.start_from_first_sample) {
      if (g.use_acc && g.use_mag)
        orientation_from_acc_mag(s.acc, s.mag, q);
      else if (g.use_acc)
        orientation_from_acc(s.acc, q);
    }
    st_.q = math::quat_normalized(q);
    st_.internal.initialising = true;
    st_.flags |= kFlagInitialising;
    if (g.use_acc) {
      st_.init.g_sum += s.acc.norm();
      ++st_.init.g_count;
    }
    if (g.use_mag) {
      const Vec3<T> m_hat = s.mag.normalized();
      if (g.use_acc) st_.init.add_mag(s.mag, m_hat, s.acc);
      st_.prev_mag_earth = math::rotate(q, m_hat);
      st_.have_prev_mag = true;
      st_.prev_inclination = std::acos(
          std::clamp(math::rotate_inverse(q, Vec3<T>(T(0), T(0), T(1))).dot(m_hat), T(-1), T(1)));
    }
  }

  detail::QuaternionEkfCore<T> core_;  // one step's scratch
  InputGate<T> gate_;                  // its limits; its state is st_.gate
  EkfState<T> st_;
};

/// EKF#1: constant Q, R^a, R^m; after initialisation the magnetic reference
/// is reset every step to the previous reading in the earth frame, its
/// horizontal part put on north (section 4.3, "a reset of magnetic reference
/// vector to its best guess").
template <typename T>
class Ekf1 final : public PaperEkfBase<T, Ekf1<T>, Ekf1Params> {
  using Base = PaperEkfBase<T, Ekf1<T>, Ekf1Params>;
  friend Base;

 public:
  explicit Ekf1(Ekf1Params p = {}) : Base(p) {}
  const char* name() const override { return "ekf1"; }
  static constexpr bool kUsesInclination = false;

 private:
  T process_variance(T) const { return T(this->p_.q_variance); }
  T acc_variance(bool, T, T, T) const { return T(this->p_.ra_variance); }
  T mag_init_variance(T, T) const { return T(this->p_.rm_variance); }
  Vec3<T> mag_reference(const Vec3<T>& prev_mag_earth, EkfInternalState<T>& st) const {
    st.mag_model = MagModel::kReference;
    return detail::north_reference(prev_mag_earth);
  }
  T mag_variance(T, T, const EkfInternalState<T>&) const { return T(this->p_.rm_variance); }
};

/// EKF#2: adaptive Q (Eq. 10), R^a (Eq. 12 then 13), magnetometer by Eq. 18
/// with R^m from Eq. 19 or 20.
template <typename T>
class Ekf2 final : public PaperEkfBase<T, Ekf2<T>, Ekf2Params> {
  using Base = PaperEkfBase<T, Ekf2<T>, Ekf2Params>;
  friend Base;

 public:
  explicit Ekf2(Ekf2Params p = {}) : Base(p) {}
  const char* name() const override { return "ekf2"; }
  static constexpr bool kUsesInclination = true;

 private:
  T process_variance(T w_norm) const { return this->p_.q(w_norm); }  // Eq. 10
  T acc_variance(bool init_phase, T a_norm, T g_avg, T y_norm) const {
    return init_phase ? this->p_.ra_init(std::abs(a_norm - g_avg))  // Eq. 12
                      : this->p_.ra(y_norm);                        // Eq. 13
  }
  T mag_init_variance(T m_norm, T m_avg) const {
    return this->p_.rm_init(std::abs(m_norm - m_avg));  // Eq. 12, magnetometer form
  }
  /// Eq. 18: the previous reading, carried by the orientation change.
  Vec3<T> mag_reference(const Vec3<T>& prev_mag_earth, EkfInternalState<T>&) const {
    return prev_mag_earth;
  }
  T mag_variance(T w_norm, T y_norm, EkfInternalState<T>& st) const {
    if (w_norm <= T(this->p_.rm_limit)) {
      st.mag_model = MagModel::kResidual;
      return this->p_.rm_residual(y_norm);  // Eq. 19
    }
    st.mag_model = MagModel::kInclination;
    return this->p_.rm_inclination(st.inclination_change);  // Eq. 20
  }
};

}  // namespace mimu::fusion
