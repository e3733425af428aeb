// Filters by name, with their parameters as JSON (for the command line, the
// tuner and the bindings). Parsing is strict: an unknown or mistyped field is
// an error naming it, never silently ignored.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/madgwick.hpp"
#include "mimu/fusion/mahony.hpp"
#include "mimu/fusion/paper_ekf.hpp"
#include "mimu/fusion/params_table.hpp"
#include "mimu/fusion/robust.hpp"
#include "mimu/fusion/static_gyro_bias.hpp"

namespace mimu::fusion {

/// Raised for bad filter names or parameter files; what() names the field.
class ParamError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Names accepted by make_filter, the default first.
const std::vector<std::string>& filter_names();

/// Whether a filter, by default, is preceded by the in-field static gyro bias
/// estimate (the paper's EKFs are; the baselines reproduce BROAD's published
/// runs, which had none).
bool uses_static_gyro_bias_by_default(const std::string& name);

/// Whether a filter, by default, is given a magnetometer row that repeats the
/// previous one as "no magnetometer sample" (the paper's EKFs are: Eq. 18
/// compares consecutive readings; the baselines get every row, as BROAD ran
/// them).
bool skips_repeated_magnetometer_by_default(const std::string& name);

/// The full parameter set of a filter with its defaults, as JSON.
nlohmann::json default_params(const std::string& name);

/// The rows of a parameter table (a filter's name, or "gyro_bias"), in the
/// struct's order, each {"name", "type" (bool/int/number), "default",
/// "bound" (any/>=0/>0), "unit", "doc"}; an adaptive variance's three numbers
/// are rows of their own ("q.variance", ...). What `mimu params` prints and
/// the Python stub's TypedDicts are generated from.
nlohmann::json describe_params(const std::string& name);

/// Names describe_params accepts: filter_names(), then "gyro_bias".
const std::vector<std::string>& params_table_names();

/// Builds a filter; `params` may hold any subset of default_params(name).
template <typename T>
std::unique_ptr<OrientationFilter<T>> make_filter(const std::string& name,
                                                  const nlohmann::json& params = {});

Ekf1Params ekf1_params_from_json(const nlohmann::json& j);
Ekf2Params ekf2_params_from_json(const nlohmann::json& j);
MadgwickParams madgwick_params_from_json(const nlohmann::json& j);
MahonyParams mahony_params_from_json(const nlohmann::json& j);
RobustParams robust_params_from_json(const nlohmann::json& j);
StaticGyroBiasParams gyro_bias_params_from_json(const nlohmann::json& j);
nlohmann::json to_json(const Ekf1Params& p);
nlohmann::json to_json(const Ekf2Params& p);
nlohmann::json to_json(const MadgwickParams& p);
nlohmann::json to_json(const MahonyParams& p);
nlohmann::json to_json(const RobustParams& p);
nlohmann::json to_json(const StaticGyroBiasParams& p);

extern template std::unique_ptr<OrientationFilter<float>> make_filter<float>(const std::string&,
                                                                             const nlohmann::json&);
extern template std::unique_ptr<OrientationFilter<double>> make_filter<double>(
    const std::string&, const nlohmann::json&);

}  // namespace mimu::fusion
