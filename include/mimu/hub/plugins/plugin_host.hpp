// Loads, runs and unloads the hub's plugins: shared objects built
// against the C ABI of plugin_abi.h, found by name in a fixed set of allowed
// folders only (a client names a plugin; it never hands the hub a path).
//
// Each loaded plugin runs in a process of its own, mimu-plugin-host
// (plugins/host), fed frames over an AF_UNIX socket with a bounded queue:
// the hub's threads never run plugin code. A plugin whose process dies
// (a segfault, an abort) or that does not return from on_frame within the
// watchdog time is logged, counted and started again after a back-off that
// doubles, up to max_restarts times, then unloaded; acquisition, recording
// and clients go on meanwhile. A plugin that reports an error from
// on_frame, lets a C++ exception escape or emits a malformed channel is
// unloaded on the spot; the message goes to the caller (failures) and to
// the log, and the hub goes on with the others.
#pragma once

#include <chrono>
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
  // What its process went through: crashes (died), hangs (killed by the
  // watchdog), restarts, and frames it did not get because its queue was
  // full or it was restarting.
  std::uint64_t crashes = 0, hangs = 0, restarts = 0, frames_skipped = 0;
};

/// How plugin processes are watched (defaults: what the hub uses).
struct PluginLimits {
  // How long process() waits for a plugin's values for the frame it was
  // just given (a healthy plugin answers in tens of microseconds); later
  // values are published with their own tick at a later call.
  std::chrono::microseconds reply_wait{2000};
  // No answer to a frame for this long: the plugin is hung, its process killed.
  std::chrono::milliseconds watchdog{500};
  std::chrono::milliseconds load_timeout{10000};  // the process starts and create returns
  std::chrono::milliseconds first_backoff{100};   // before the first restart; doubles
  std::chrono::milliseconds max_backoff{5000};
  unsigned max_restarts = 5;      // then the plugin is unloaded
  std::size_t queue_frames = 64;  // frames sent and not yet answered, per plugin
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

  /// `host_exe`: the mimu-plugin-host binary; empty: $MIMU_PLUGIN_HOST, else
  /// next to the running executable, else the build tree's.
  explicit PluginHost(std::vector<std::filesystem::path> allowed_dirs,
                      std::filesystem::path host_exe = {}, PluginLimits limits = {});
  ~PluginHost();
  PluginHost(const PluginHost&) = delete;
  PluginHost& operator=(const PluginHost&) = delete;

  /// Where error messages go (default: standard error, one line each).
  void set_logger(Logger logger);
  void set_limits(const PluginLimits& limits);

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

  /// Gives `frame` to every loaded plugin and appends the values that have
  /// arrived (this frame's, or an earlier one's from a slow plugin) to `out`.
  /// A failing plugin is unloaded, a crashed or hung one restarted; each
  /// such event's message is appended to `failures`.
  void process(const Frame& frame, std::vector<DerivedValue>& out,
               std::vector<std::string>& failures);

 private:
  struct Loaded;
  std::filesystem::path find(const std::string& name) const;
  void log(const std::string& message) const;
  void report(const std::string& message, std::vector<std::string>& failures) const;

  std::vector<std::filesystem::path> dirs_;
  std::filesystem::path host_exe_;
  PluginLimits limits_;
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<Loaded>> plugins_;
  std::vector<mimu_plugin_node> nodes_;  // reused per frame: no allocation per tick
  std::uint64_t next_id_ = 1;
  Logger logger_;
};

}  // namespace mimu::hub
