// One plugin shared object loaded into the current process and one instance
// of it: dlopen, the ABI checks, create, on_frame with every emitted channel
// checked, destroy and dlclose. The hub never does this in its own process:
// the plugin host process (plugins/host/mimu_plugin_host.cpp) does, so that
// a plugin that crashes or hangs takes only that process down
// (plugin_host.hpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "mimu/hub/plugins/plugin_abi.h"

namespace mimu::hub {

/// One channel value a plugin emitted for one frame.
struct EmittedValue {
  std::string name;
  int node;  // node index, or -1 for a chain-wide value
  double value;
};

class PluginInstance {
 public:
  /// Loads the shared object at `path` (already found and checked by the
  /// caller) and creates an instance with `config_json`. Throws
  /// std::runtime_error "plugin '<name>': ..." for a library that does not
  /// load, a missing entry point, a wrong ABI version, an incomplete API
  /// table, a create that fails or throws.
  PluginInstance(const std::string& name, const std::string& path, const std::string& config_json,
                 std::size_t node_count, double rate_hz);
  ~PluginInstance();
  PluginInstance(const PluginInstance&) = delete;
  PluginInstance& operator=(const PluginInstance&) = delete;

  std::string name() const { return api_->name; }
  std::string version() const { return api_->version; }
  std::string description() const { return api_->description ? api_->description : ""; }

  /// Runs on_frame. Returns "" and the emitted values, or what went wrong
  /// (an error the plugin reported, an exception, a malformed channel); on
  /// an error `out` is left empty.
  std::string on_frame(const mimu_plugin_frame& frame, std::vector<EmittedValue>& out);

 private:
  void* handle_ = nullptr;
  const mimu_plugin_api* api_ = nullptr;
  void* instance_ = nullptr;
  std::size_t node_count_ = 0;
};

}  // namespace mimu::hub
