// One field table per filter parameter struct: each row names a field, points
// at its member, says what values it takes, its unit and what it means. The
// JSON reader and writer, their validation, `mimu params` (the defaults,
// documented) and the Python stub's TypedDicts are all generated from these
// rows, so a field is described once. A static_assert keeps each table as
// long as its struct: a field added to a struct without a row does not
// compile.
//
// Header-only, standard library only (no JSON here: that is the config
// layer's registry, which walks these tables).
#pragma once

#include <array>
#include <cstddef>
#include <string_view>
#include <variant>

#include "mimu/fusion/madgwick.hpp"
#include "mimu/fusion/mahony.hpp"
#include "mimu/fusion/paper_ekf.hpp"
#include "mimu/fusion/robust.hpp"
#include "mimu/fusion/static_gyro_bias.hpp"

namespace mimu::fusion {

/// What values a numeric field takes (checked when parameters are read).
enum class FieldBound : unsigned char {
  kAny,          // any finite number
  kNonNegative,  // >= 0 (0 often means "off", the row's text says so)
  kPositive,     // > 0
};

/// One row of a parameter table.
template <typename P>
struct ParamField {
  std::string_view name;  // the JSON key
  std::variant<bool P::*, int P::*, double P::*, AdaptiveVariance P::*> member;
  FieldBound bound;
  std::string_view unit;  // "" for flags and pure numbers
  std::string_view doc;   // one line: what it does, with the equation or paper it follows
};

/// ParamsTable<P>::name is the table's JSON name (the filter's registry name,
/// or "gyro_bias"); ParamsTable<P>::fields its rows in the struct's order.
template <typename P>
struct ParamsTable;

namespace detail {
/// Converts to anything: counts an aggregate's fields by how many of these
/// its brace initialiser accepts.
struct AnyField {
  template <typename U>
  constexpr operator U() const noexcept;  // NOLINT(google-explicit-constructor): by design
};

template <typename P, typename... A>
constexpr std::size_t aggregate_field_count() {
  if constexpr (requires { P{A{}..., AnyField{}}; }) {
    return aggregate_field_count<P, A..., AnyField>();
  } else {
    return sizeof...(A);
  }
}

template <typename P, std::size_t N>
constexpr bool table_is_complete(const std::array<ParamField<P>, N>& /*rows*/) {
  return aggregate_field_count<P>() == N;
}
}  // namespace detail

template <>
struct ParamsTable<RobustParams> {
  using P = RobustParams;
  static constexpr std::string_view name = "robust";
  static constexpr std::array<ParamField<P>, 38> fields{{
      {"use_magnetometer", &P::use_magnetometer, FieldBound::kAny, "",
       "false: 6D, heading from the gyro alone"},
      {"tau_acc", &P::tau_acc, FieldBound::kNonNegative, "s",
       "time constant of the specific-force low-pass in the almost-inertial frame (VQF's tau_acc)"},
      {"acc_butterworth", &P::acc_butterworth, FieldBound::kAny, "",
       "second-order Butterworth low-pass (false: two first-order stages)"},
      {"tau_mag", &P::tau_mag, FieldBound::kNonNegative, "s",
       "heading time constant while the field matches its learned reference"},
      {"acc_reject", &P::acc_reject, FieldBound::kNonNegative, "m/s^2",
       "| |a| - g | above this is an impact and not fed (0: off)"},
      {"bias_at_rest", &P::bias_at_rest, FieldBound::kAny, "",
       "gyro bias measured while at rest (rest detector below)"},
      {"bias_in_motion", &P::bias_in_motion, FieldBound::kAny, "",
       "gyro bias measured in motion from the inclination corrections"},
      {"bias_sigma_init_dps", &P::bias_sigma_init_dps, FieldBound::kPositive, "deg/s",
       "prior standard deviation of the gyro bias (VQF's 0.5)"},
      {"bias_drift_dps", &P::bias_drift_dps, FieldBound::kNonNegative, "deg/s/sqrt(s)",
       "random walk of the true bias (process noise of the bias Kalman filter)"},
      {"bias_motion_noise", &P::bias_motion_noise, FieldBound::kPositive, "deg/s*sqrt(s)",
       "noise density of the in-motion bias measurement"},
      {"bias_motion_rate_dps", &P::bias_motion_rate_dps, FieldBound::kNonNegative, "deg/s",
       "rotation rate that doubles the in-motion measurement's variance (gyro scale errors; 0: "
       "off)"},
      {"bias_rest_noise", &P::bias_rest_noise, FieldBound::kPositive, "deg/s*sqrt(s)",
       "noise density of the at-rest bias measurement"},
      {"bias_tau_lp", &P::bias_tau_lp, FieldBound::kNonNegative, "s",
       "low-pass of the corrections read as a bias measurement"},
      {"bias_motion_heading", &P::bias_motion_heading, FieldBound::kAny, "",
       "heading corrections count as a bias measurement too"},
      {"bias_max_dps", &P::bias_max_dps, FieldBound::kPositive, "deg/s",
       "|bias| is clamped to this (VQF's 2)"},
      {"rest_gyr_threshold_dps", &P::rest_gyr_threshold_dps, FieldBound::kPositive, "deg/s",
       "rest: gyro deviation from its low-pass below this (VQF's 2)"},
      {"rest_acc_threshold", &P::rest_acc_threshold, FieldBound::kPositive, "m/s^2",
       "rest: accelerometer deviation from its low-pass below this (VQF's 0.5)"},
      {"rest_tau_lp", &P::rest_tau_lp, FieldBound::kNonNegative, "s",
       "the low-pass the rest deviations are taken from"},
      {"rest_min_duration_s", &P::rest_min_duration_s, FieldBound::kNonNegative, "s",
       "this long below both thresholds is rest (VQF's 1.5)"},
      {"mag_rejection", &P::mag_rejection, FieldBound::kAny, "",
       "reject magnetometer samples whose norm or dip leave the reference"},
      {"mag_norm_threshold", &P::mag_norm_threshold, FieldBound::kPositive, "",
       "relative deviation of |m| from the reference that rejects a sample"},
      {"mag_dip_threshold_deg", &P::mag_dip_threshold_deg, FieldBound::kPositive, "deg",
       "dip deviation from the reference that rejects a sample"},
      {"mag_innovation_threshold_deg", &P::mag_innovation_threshold_deg, FieldBound::kNonNegative,
       "deg", "heading innovation that rejects a sample (0: off)"},
      {"mag_ref_tau", &P::mag_ref_tau, FieldBound::kNonNegative, "s",
       "time constant with which the reference follows accepted samples"},
      {"mag_ref_learn_s", &P::mag_ref_learn_s, FieldBound::kNonNegative, "s",
       "after the start every sample teaches the reference for this long"},
      {"mag_min_undisturbed_s", &P::mag_min_undisturbed_s, FieldBound::kNonNegative, "s",
       "the field must be undisturbed this long before its samples count"},
      {"mag_max_rejection_s", &P::mag_max_rejection_s, FieldBound::kNonNegative, "s",
       "a steady new field is accepted after this much rejection (VQF's 60)"},
      {"mag_new_field_tau", &P::mag_new_field_tau, FieldBound::kNonNegative, "s",
       "low-pass of the candidate new field"},
      {"mag_fast_tau", &P::mag_fast_tau, FieldBound::kNonNegative, "s",
       "heading time constant right after a new field is accepted"},
      {"mag_fast_duration_s", &P::mag_fast_duration_s, FieldBound::kNonNegative, "s",
       "how long mag_fast_tau is used (0: off)"},
      {"mag_confidence_norm", &P::mag_confidence_norm, FieldBound::kNonNegative, "",
       "relative |m| deviation that doubles tau_mag (0: off)"},
      {"mag_confidence_dip_deg", &P::mag_confidence_dip_deg, FieldBound::kNonNegative, "deg",
       "dip deviation that doubles tau_mag (0: off)"},
      {"start_from_first_sample", &P::start_from_first_sample, FieldBound::kAny, "",
       "start from the first sample's orientation (false: identity, as the paper)"},
      {"stance_update", &P::stance_update, FieldBound::kAny, "",
       "stance-phase gravity update for a foot sensor: the low-passed specific force is pulled "
       "to the measured one while the foot stands (Foxlin 2005; Skog et al. 2010)"},
      {"stance_gyr_threshold_dps", &P::stance_gyr_threshold_dps, FieldBound::kPositive, "deg/s",
       "stance: |w - bias| below this"},
      {"stance_acc_threshold", &P::stance_acc_threshold, FieldBound::kPositive, "m/s^2",
       "stance: | |a| - g | below this"},
      {"stance_min_duration_s", &P::stance_min_duration_s, FieldBound::kNonNegative, "s",
       "stance: both conditions this long before the pull starts"},
      {"stance_tau", &P::stance_tau, FieldBound::kNonNegative, "s",
       "time constant of the stance pull toward the measured specific force"},
  }};
  static_assert(detail::table_is_complete(fields), "a RobustParams field has no row here");
};

template <>
struct ParamsTable<Ekf1Params> {
  using P = Ekf1Params;
  static constexpr std::string_view name = "ekf1";
  static constexpr std::array<ParamField<P>, 6> fields{{
      {"q_variance", &P::q_variance, FieldBound::kPositive, "",
       "Q = q_variance I per step, on quaternion components"},
      {"ra_variance", &P::ra_variance, FieldBound::kPositive, "",
       "R^a = ra_variance I, on unit-vector components"},
      {"rm_variance", &P::rm_variance, FieldBound::kPositive, "",
       "R^m = rm_variance I, on unit-vector components"},
      {"p0", &P::p0, FieldBound::kPositive, "", "P0 = p0 I"},
      {"init_duration_s", &P::init_duration_s, FieldBound::kNonNegative, "s",
       "g_avg and m_avg are averaged over this first period"},
      {"start_from_first_sample", &P::start_from_first_sample, FieldBound::kAny, "",
       "start from the first sample's orientation (false: the paper's identity)"},
  }};
  static_assert(detail::table_is_complete(fields), "an Ekf1Params field has no row here");
};

template <>
struct ParamsTable<Ekf2Params> {
  using P = Ekf2Params;
  static constexpr std::string_view name = "ekf2";
  static constexpr std::array<ParamField<P>, 10> fields{{
      {"q", &P::q, FieldBound::kAny, "", "Eq. 10: Q from |omega_bar| (rad/s)"},
      {"ra_init", &P::ra_init, FieldBound::kAny, "",
       "Eq. 12: R^a during initialisation from | |a| - g_avg | (m/s^2)"},
      {"ra", &P::ra, FieldBound::kAny, "", "Eq. 13: R^a from |y_a|"},
      {"rm_init", &P::rm_init, FieldBound::kAny, "",
       "Eq. 12 for the magnetometer, from | |m| - m_avg | (uT)"},
      {"rm_residual", &P::rm_residual, FieldBound::kAny, "", "Eq. 19: R^m from |y_m|"},
      {"rm_inclination", &P::rm_inclination, FieldBound::kAny, "",
       "Eq. 20: R^m from the inclination change (rad)"},
      {"rm_limit", &P::rm_limit, FieldBound::kNonNegative, "rad/s",
       "Eq. 19 is used while |omega_bar| is at most this, Eq. 20 above"},
      {"p0", &P::p0, FieldBound::kPositive, "", "P0 = p0 I"},
      {"init_duration_s", &P::init_duration_s, FieldBound::kNonNegative, "s",
       "g_avg and m_avg are averaged over this first period"},
      {"start_from_first_sample", &P::start_from_first_sample, FieldBound::kAny, "",
       "start from the first sample's orientation (false: the paper's identity)"},
  }};
  static_assert(detail::table_is_complete(fields), "an Ekf2Params field has no row here");
};

template <>
struct ParamsTable<MadgwickParams> {
  using P = MadgwickParams;
  static constexpr std::string_view name = "madgwick";
  static constexpr std::array<ParamField<P>, 4> fields{{
      {"beta", &P::beta, FieldBound::kNonNegative, "rad/s", "gradient-descent gain"},
      {"original_form", &P::original_form, FieldBound::kAny, "",
       "keep the original code's half-field slip (as BROAD ran it)"},
      {"start_from_first_sample", &P::start_from_first_sample, FieldBound::kAny, "",
       "start from the first sample's TRIAD orientation (false: identity)"},
      {"broad_start", &P::broad_start, FieldBound::kAny, "",
       "BROAD's own start recipe, only to reproduce its published figures"},
  }};
  static_assert(detail::table_is_complete(fields), "a MadgwickParams field has no row here");
};

template <>
struct ParamsTable<MahonyParams> {
  using P = MahonyParams;
  static constexpr std::string_view name = "mahony";
  static constexpr std::array<ParamField<P>, 4> fields{{
      {"kp", &P::kp, FieldBound::kNonNegative, "rad/s",
       "proportional gain (enters the update as 2 kp)"},
      {"ki", &P::ki, FieldBound::kNonNegative, "rad/s^2",
       "integral gain (enters the update as 2 ki)"},
      {"start_from_first_sample", &P::start_from_first_sample, FieldBound::kAny, "",
       "start from the first sample's TRIAD orientation (false: identity)"},
      {"broad_start", &P::broad_start, FieldBound::kAny, "",
       "BROAD's own start recipe, only to reproduce its published figures"},
  }};
  static_assert(detail::table_is_complete(fields), "a MahonyParams field has no row here");
};

template <>
struct ParamsTable<StaticGyroBiasParams> {
  using P = StaticGyroBiasParams;
  static constexpr std::string_view name = "gyro_bias";
  static constexpr std::array<ParamField<P>, 5> fields{{
      {"max_duration_s", &P::max_duration_s, FieldBound::kNonNegative, "s",
       "stop averaging after this much rest"},
      {"min_duration_s", &P::min_duration_s, FieldBound::kNonNegative, "s",
       "with less rest than this no bias is estimated"},
      {"gyr_threshold", &P::gyr_threshold, FieldBound::kPositive, "rad/s",
       "|gyr - mean| above this is motion"},
      {"acc_threshold", &P::acc_threshold, FieldBound::kPositive, "m/s^2",
       "| |a| - mean |a| | above this is motion"},
      {"motion_samples", &P::motion_samples, FieldBound::kPositive, "",
       "this many consecutive motion samples end the rest"},
  }};
  static_assert(detail::table_is_complete(fields), "a StaticGyroBiasParams field has no row here");
};

/// The three numbers of an adaptive covariance (Eq. 10, 12, 13, 19, 20).
struct AdaptiveVarianceTable {
  using P = AdaptiveVariance;
  static constexpr std::array<ParamField<P>, 3> fields{{
      {"variance", &P::variance, FieldBound::kPositive, "", "the variance below the threshold"},
      {"scale", &P::scale, FieldBound::kNonNegative, "", "growth per unit of x above it"},
      {"threshold", &P::threshold, FieldBound::kAny, "", "where the growth starts"},
  }};
  static_assert(detail::table_is_complete(fields), "an AdaptiveVariance field has no row here");
};

}  // namespace mimu::fusion
