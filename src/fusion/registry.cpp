#include "mimu/fusion/registry.hpp"

#include <fmt/format.h>

#include <functional>
#include <map>

namespace mimu::fusion {

using nlohmann::json;

namespace {

/// Reads the fields of one JSON object into C++ fields, refusing unknown
/// names and wrong types with the path of the offending field.
class FieldReader {
 public:
  FieldReader(const json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_null() && !j_.is_object())
      throw ParamError(fmt::format("{}: expected a JSON object", path_));
  }

  void number(const char* key, double& out) {
    seen_.push_back(key);
    if (!j_.is_object() || !j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number())
      throw ParamError(fmt::format("{}.{}: expected a number, got {}", path_, key, v.dump()));
    out = v.get<double>();
    if (!std::isfinite(out)) throw ParamError(fmt::format("{}.{}: must be finite", path_, key));
  }
  void non_negative(const char* key, double& out) {
    number(key, out);
    if (out < 0) throw ParamError(fmt::format("{}.{}: must be >= 0, got {}", path_, key, out));
  }
  void positive(const char* key, double& out) {
    number(key, out);
    if (!(out > 0)) throw ParamError(fmt::format("{}.{}: must be > 0, got {}", path_, key, out));
  }
  void integer(const char* key, int& out) {
    seen_.push_back(key);
    if (!j_.is_object() || !j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number_integer())
      throw ParamError(fmt::format("{}.{}: expected an integer, got {}", path_, key, v.dump()));
    out = v.get<int>();
  }
  void boolean(const char* key, bool& out) {
    seen_.push_back(key);
    if (!j_.is_object() || !j_.contains(key)) return;
    const json& v = j_.at(key);
    if (!v.is_boolean())
      throw ParamError(fmt::format("{}.{}: expected true or false, got {}", path_, key, v.dump()));
    out = v.get<bool>();
  }
  void adaptive(const char* key, AdaptiveVariance& out) {
    seen_.push_back(key);
    if (!j_.is_object() || !j_.contains(key)) return;
    FieldReader r(j_.at(key), path_ + "." + key);
    r.positive("variance", out.variance);
    r.non_negative("scale", out.scale);
    r.number("threshold", out.threshold);
    r.finish();
  }
  /// Any field not read is a typo or a field of another filter: refuse it.
  void finish() const {
    if (!j_.is_object()) return;
    for (const auto& [k, v] : j_.items()) {
      (void)v;
      if (std::find(seen_.begin(), seen_.end(), k) == seen_.end()) {
        std::string known;
        for (const auto& s : seen_) known += (known.empty() ? "" : ", ") + s;
        throw ParamError(fmt::format("{}: unknown field '{}' (known: {})", path_, k, known));
      }
    }
  }

 private:
  const json& j_;
  std::string path_;
  std::vector<std::string> seen_;
};

json adaptive_json(const AdaptiveVariance& a) {
  return {{"variance", a.variance}, {"scale", a.scale}, {"threshold", a.threshold}};
}

}  // namespace

const std::vector<std::string>& filter_names() {
  static const std::vector<std::string> names = {"robust", "ekf2", "ekf1", "madgwick", "mahony"};
  return names;
}

namespace {
/// The paper's EKFs, as opposed to the baselines reproducing BROAD's runs.
bool is_paper_ekf(const std::string& name) {
  return name == "ekf1" || name == "ekf2";
}
}  // namespace

bool uses_static_gyro_bias_by_default(const std::string& name) {
  return is_paper_ekf(name);
}

bool skips_repeated_magnetometer_by_default(const std::string& name) {
  // The robust filter's heading time constant counts real magnetometer
  // samples too: a held value is no new information.
  return is_paper_ekf(name) || name == "robust";
}

Ekf1Params ekf1_params_from_json(const json& j) {
  Ekf1Params p;
  FieldReader r(j, "ekf1");
  r.positive("q_variance", p.q_variance);
  r.positive("ra_variance", p.ra_variance);
  r.positive("rm_variance", p.rm_variance);
  r.positive("p0", p.p0);
  r.non_negative("init_duration_s", p.init_duration_s);
  r.boolean("start_from_first_sample", p.start_from_first_sample);
  r.finish();
  return p;
}

Ekf2Params ekf2_params_from_json(const json& j) {
  Ekf2Params p;
  FieldReader r(j, "ekf2");
  r.adaptive("q", p.q);
  r.adaptive("ra_init", p.ra_init);
  r.adaptive("ra", p.ra);
  r.adaptive("rm_init", p.rm_init);
  r.adaptive("rm_residual", p.rm_residual);
  r.adaptive("rm_inclination", p.rm_inclination);
  r.non_negative("rm_limit", p.rm_limit);
  r.positive("p0", p.p0);
  r.non_negative("init_duration_s", p.init_duration_s);
  r.boolean("start_from_first_sample", p.start_from_first_sample);
  r.finish();
  return p;
}

MadgwickParams madgwick_params_from_json(const json& j) {
  MadgwickParams p;
  FieldReader r(j, "madgwick");
  r.non_negative("beta", p.beta);
  r.boolean("original_form", p.original_form);
  r.boolean("start_from_first_sample", p.start_from_first_sample);
  r.boolean("broad_start", p.broad_start);
  r.finish();
  return p;
}

MahonyParams mahony_params_from_json(const json& j) {
  MahonyParams p;
  FieldReader r(j, "mahony");
  r.non_negative("kp", p.kp);
  r.non_negative("ki", p.ki);
  r.boolean("start_from_first_sample", p.start_from_first_sample);
  r.boolean("broad_start", p.broad_start);
  r.finish();
  return p;
}

RobustParams robust_params_from_json(const json& j) {
  RobustParams p;
  FieldReader r(j, "robust");
  r.boolean("use_magnetometer", p.use_magnetometer);
  r.non_negative("tau_acc", p.tau_acc);
  r.boolean("acc_butterworth", p.acc_butterworth);
  r.non_negative("tau_mag", p.tau_mag);
  r.non_negative("acc_reject", p.acc_reject);
  r.boolean("bias_at_rest", p.bias_at_rest);
  r.boolean("bias_in_motion", p.bias_in_motion);
  r.positive("bias_sigma_init_dps", p.bias_sigma_init_dps);
  r.non_negative("bias_drift_dps", p.bias_drift_dps);
  r.positive("bias_motion_noise", p.bias_motion_noise);
  r.positive("bias_rest_noise", p.bias_rest_noise);
  r.non_negative("bias_tau_lp", p.bias_tau_lp);
  r.boolean("bias_motion_heading", p.bias_motion_heading);
  r.positive("bias_max_dps", p.bias_max_dps);
  r.positive("rest_gyr_threshold_dps", p.rest_gyr_threshold_dps);
  r.positive("rest_acc_threshold", p.rest_acc_threshold);
  r.non_negative("rest_tau_lp", p.rest_tau_lp);
  r.non_negative("rest_min_duration_s", p.rest_min_duration_s);
  r.boolean("mag_rejection", p.mag_rejection);
  r.positive("mag_norm_threshold", p.mag_norm_threshold);
  r.positive("mag_dip_threshold_deg", p.mag_dip_threshold_deg);
  r.non_negative("mag_innovation_threshold_deg", p.mag_innovation_threshold_deg);
  r.non_negative("mag_ref_tau", p.mag_ref_tau);
  r.non_negative("mag_ref_learn_s", p.mag_ref_learn_s);
  r.non_negative("mag_min_undisturbed_s", p.mag_min_undisturbed_s);
  r.non_negative("mag_max_rejection_s", p.mag_max_rejection_s);
  r.non_negative("mag_new_field_tau", p.mag_new_field_tau);
  r.non_negative("mag_fast_tau", p.mag_fast_tau);
  r.non_negative("mag_fast_duration_s", p.mag_fast_duration_s);
  r.non_negative("mag_confidence_norm", p.mag_confidence_norm);
  r.non_negative("mag_confidence_dip_deg", p.mag_confidence_dip_deg);
  r.boolean("start_from_first_sample", p.start_from_first_sample);
  r.finish();
  return p;
}

StaticGyroBiasParams gyro_bias_params_from_json(const json& j) {
  StaticGyroBiasParams p;
  FieldReader r(j, "gyro_bias");
  r.non_negative("max_duration_s", p.max_duration_s);
  r.non_negative("min_duration_s", p.min_duration_s);
  r.positive("gyr_threshold", p.gyr_threshold);
  r.positive("acc_threshold", p.acc_threshold);
  r.integer("motion_samples", p.motion_samples);
  r.finish();
  return p;
}

json to_json(const Ekf1Params& p) {
  return {{"q_variance", p.q_variance},
          {"ra_variance", p.ra_variance},
          {"rm_variance", p.rm_variance},
          {"p0", p.p0},
          {"init_duration_s", p.init_duration_s},
          {"start_from_first_sample", p.start_from_first_sample}};
}

json to_json(const Ekf2Params& p) {
  return {{"q", adaptive_json(p.q)},
          {"ra_init", adaptive_json(p.ra_init)},
          {"ra", adaptive_json(p.ra)},
          {"rm_init", adaptive_json(p.rm_init)},
          {"rm_residual", adaptive_json(p.rm_residual)},
          {"rm_inclination", adaptive_json(p.rm_inclination)},
          {"rm_limit", p.rm_limit},
          {"p0", p.p0},
          {"init_duration_s", p.init_duration_s},
          {"start_from_first_sample", p.start_from_first_sample}};
}

json to_json(const MadgwickParams& p) {
  return {{"beta", p.beta},
          {"original_form", p.original_form},
          {"start_from_first_sample", p.start_from_first_sample},
          {"broad_start", p.broad_start}};
}

json to_json(const MahonyParams& p) {
  return {{"kp", p.kp},
          {"ki", p.ki},
          {"start_from_first_sample", p.start_from_first_sample},
          {"broad_start", p.broad_start}};
}

json to_json(const RobustParams& p) {
  return {{"use_magnetometer", p.use_magnetometer},
          {"tau_acc", p.tau_acc},
          {"acc_butterworth", p.acc_butterworth},
          {"tau_mag", p.tau_mag},
          {"acc_reject", p.acc_reject},
          {"bias_at_rest", p.bias_at_rest},
          {"bias_in_motion", p.bias_in_motion},
          {"bias_sigma_init_dps", p.bias_sigma_init_dps},
          {"bias_drift_dps", p.bias_drift_dps},
          {"bias_motion_noise", p.bias_motion_noise},
          {"bias_rest_noise", p.bias_rest_noise},
          {"bias_tau_lp", p.bias_tau_lp},
          {"bias_motion_heading", p.bias_motion_heading},
          {"bias_max_dps", p.bias_max_dps},
          {"rest_gyr_threshold_dps", p.rest_gyr_threshold_dps},
          {"rest_acc_threshold", p.rest_acc_threshold},
          {"rest_tau_lp", p.rest_tau_lp},
          {"rest_min_duration_s", p.rest_min_duration_s},
          {"mag_rejection", p.mag_rejection},
          {"mag_norm_threshold", p.mag_norm_threshold},
          {"mag_dip_threshold_deg", p.mag_dip_threshold_deg},
          {"mag_innovation_threshold_deg", p.mag_innovation_threshold_deg},
          {"mag_ref_tau", p.mag_ref_tau},
          {"mag_ref_learn_s", p.mag_ref_learn_s},
          {"mag_min_undisturbed_s", p.mag_min_undisturbed_s},
          {"mag_max_rejection_s", p.mag_max_rejection_s},
          {"mag_new_field_tau", p.mag_new_field_tau},
          {"mag_fast_tau", p.mag_fast_tau},
          {"mag_fast_duration_s", p.mag_fast_duration_s},
          {"mag_confidence_norm", p.mag_confidence_norm},
          {"mag_confidence_dip_deg", p.mag_confidence_dip_deg},
          {"start_from_first_sample", p.start_from_first_sample}};
}

json to_json(const StaticGyroBiasParams& p) {
  return {{"max_duration_s", p.max_duration_s},
          {"min_duration_s", p.min_duration_s},
          {"gyr_threshold", p.gyr_threshold},
          {"acc_threshold", p.acc_threshold},
          {"motion_samples", p.motion_samples}};
}

json default_params(const std::string& name) {
  if (name == "ekf1") return to_json(Ekf1Params{});
  if (name == "ekf2") return to_json(Ekf2Params{});
  if (name == "madgwick") return to_json(MadgwickParams{});
  if (name == "mahony") return to_json(MahonyParams{});
  if (name == "robust") return to_json(RobustParams{});
  throw ParamError(
      fmt::format("unknown filter '{}' (known: {})", name, fmt::join(filter_names(), ", ")));
}

template <typename T>
std::unique_ptr<OrientationFilter<T>> make_filter(const std::string& name, const json& params) {
  if (name == "ekf1") return std::make_unique<Ekf1<T>>(ekf1_params_from_json(params));
  if (name == "ekf2") return std::make_unique<Ekf2<T>>(ekf2_params_from_json(params));
  if (name == "madgwick") return std::make_unique<Madgwick<T>>(madgwick_params_from_json(params));
  if (name == "mahony") return std::make_unique<Mahony<T>>(mahony_params_from_json(params));
  if (name == "robust") return std::make_unique<RobustFilter<T>>(robust_params_from_json(params));
  throw ParamError(
      fmt::format("unknown filter '{}' (known: {})", name, fmt::join(filter_names(), ", ")));
}

template std::unique_ptr<OrientationFilter<float>> make_filter<float>(const std::string&,
                                                                      const json&);
template std::unique_ptr<OrientationFilter<double>> make_filter<double>(const std::string&,
                                                                        const json&);

}  // namespace mimu::fusion
