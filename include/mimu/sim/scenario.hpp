// Built-in scenarios (the paper's experiments, section 5) and scenario files.
//
// A ScenarioConfig is everything that defines a session; default_config(name)
// gives a built-in one, read_scenario_json() starts from the built-in named by
// the file's "scenario" field and applies the file's fields (docs/simulator.md
// has the schema), build_scenario() turns it into bodies, nodes and world.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "mimu/sim/gait.hpp"
#include "mimu/sim/handheld.hpp"
#include "mimu/sim/simulator.hpp"

namespace mimu::sim {

/// A bad scenario name, file or field; what() names the file and the field.
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ScenarioConfig {
  std::string scenario = "handheld";  // built-in kind the session is built from
  double duration_s = 60.0;
  double rate_hz = 1000.0;
  double mag_rate_hz = 500.0;
  std::uint64_t seed = 1;
  int nodes = 1;
  std::string sensor_preset = "icm20602";
  SensorModel sensor;
  bool calibrated = false;  // S = I, b = 0: only the stochastic errors remain
  double internal_rate_hz = 10000.0;

  double gravity = 9.81;
  Vec3 field_ut = Vec3(0.0, 19.0, -45.0);
  double field_variation_ut = 3.0;  // per building source, at the workspace
  int building_sources = 6;
  std::vector<Disturbance> disturbances;  // placed explicitly
  bool auto_disturbances = false;         // `magnetic`: place them on the rests
  bool auto_tremor = false;               // `tremor`: tremor on the rests

  HandheldParams handheld;
  GaitParams gait;
};

std::vector<std::string> scenario_names();

/// The built-in scenario `name`; ScenarioError listing the names otherwise.
ScenarioConfig default_config(const std::string& name);

/// Reads a scenario file; ScenarioError "<file>: field '<a.b>': <what>" on an
/// unknown field, a wrong type or value, or bad JSON.
ScenarioConfig read_scenario_json(const std::string& path);

/// Bodies, nodes and environment of the configured session.
Scenario build_scenario(const ScenarioConfig& c);

SimOptions sim_options(const ScenarioConfig& c);

}  // namespace mimu::sim
