// The seam between the hub's control requests and whatever runs plugins:
// the PluginHost (dlopen of user-compiled shared objects, plugin_host.hpp,
// wired by hub_glue.cpp) or the built-in ones below.
// Names only, never paths: a service loads from its configured folders.
#pragma once

#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/frame_sink.hpp"

namespace mimu::hub {

class PluginService {
 public:
  virtual ~PluginService() = default;
  /// Returns the instance's description {"id","name","version",...}; throws
  /// std::runtime_error (unknown name, refused name, failed create).
  virtual nlohmann::json load(const std::string& name, const nlohmann::json& config,
                              std::size_t node_count, double rate_hz) = 0;
  virtual void unload(const std::string& id) = 0;  // throws for an unknown id
  virtual nlohmann::json list() const = 0;
  virtual std::vector<std::string> available() const = 0;
  /// The pipeline stage that runs the loaded instances.
  virtual std::shared_ptr<FrameStage> stage() = 0;
};

/// Throws std::runtime_error when `name` could name a path ('/', '\\', "..", empty).
void check_plugin_name(const std::string& name);

/// Plugins compiled into the hub: "gyro_norm" (per node |gyr|, rad/s, of the
/// calibrated gyro) and "test_fail" (fails after config.frames frames, to
/// exercise the failure path end to end).
class BuiltinPlugins : public PluginService,
                       public FrameStage,
                       public std::enable_shared_from_this<BuiltinPlugins> {
 public:
  nlohmann::json load(const std::string& name, const nlohmann::json& config, std::size_t node_count,
                      double rate_hz) override;
  void unload(const std::string& id) override;
  nlohmann::json list() const override;
  std::vector<std::string> available() const override;
  std::shared_ptr<FrameStage> stage() override { return shared_from_this(); }
  void process(const Frame& frame, std::vector<ChannelValue>& out,
               std::vector<std::string>& failures) override;

 private:
  struct Instance {
    std::string id, name;
    std::uint64_t fail_after = 0;  // test_fail
    std::uint64_t frames = 0;
  };
  mutable std::mutex mutex_;
  std::vector<Instance> instances_;
  int next_id_ = 1;
};

}  // namespace mimu::hub
