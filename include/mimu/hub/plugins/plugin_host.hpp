// Loads, runs and unloads the hub's plugins: shared objects built
// against the C ABI of plugin_abi.h, found by name in a fixed set of allowed
// folders only (a client names a plugin; it never hands the hub a path).
//
// A plugin that reports an error from on_frame, lets a C++ exception escape
// or emits a malformed channel is unloaded on the spot; the message goes to
// the caller (failures) and to the log, and the hub goes on with the others.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/frame.hpp"
#include "mimu/hub/plugins/plugin_abi.h"

namespace mimu::hub {

struct PluginInfo {
  std::string id;  // unique per loaded instance: "<name>-<n>"
  std::string name, version, description;
  std::string path;  // the canonical path of the shared object
};

/// One value a plugin published for one frame.
struct DerivedValue {
  std::string plugin_id, name;
  int node;  // node index, or -1 for a chain-wide value
  double value;
  std::uint64_t tick;
};

class PluginHost {
 public:
  using Logger = std::function<void(const std::string&)>;

  explicit PluginHost(std::vector<std::filesystem::path> allowed_dirs);
  ~PluginHost();
  PluginHost(const PluginHost&) = delete;
  PluginHost& operator=(const PluginHost&) = delete;

  /// Where error messages go (default: standard error, one line each).
  void set_logger(Logger logger);

  /// Loads plugin `name` (lib<name>.so or <name>.so in an allowed folder)
  /// and creates an instance with `config`. Throws std::runtime_error naming
  /// the plugin for a refused name ('/', '\\', "..", empty), a plugin not
  /// found, a wrong ABI version, a missing entry point or a failed create.
  PluginInfo load(const std::string& name, const nlohmann::json& config, std::size_t node_count,
                  double rate_hz);
  /// Destroys the instance and closes the library; throws for an unknown id.
  void unload(const std::string& id);
  std::vector<PluginInfo> list() const;
  /// Plugin names found in the allowed folders, sorted, without duplicates.
  std::vector<std::string> available() const;

  /// Runs every loaded plugin on `frame`, appending their values to `out`.
  /// A failing plugin is unloaded and its message appended to `failures`.
  void process(const Frame& frame, std::vector<DerivedValue>& out,
               std::vector<std::string>& failures);

 private:
  struct Loaded;
  std::filesystem::path find(const std::string& name) const;
  void log(const std::string& message) const;

  std::vector<std::filesystem::path> dirs_;
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<Loaded>> plugins_;
  std::vector<mimu_plugin_node> nodes_;  // reused per frame: no allocation per tick
  std::uint64_t next_id_ = 1;
  Logger logger_;
};

}  // namespace mimu::hub
