// The whole hub: a node source, the pipeline, the control
// handler, recording, plugins and the TCP server, put together from
// HubOptions. `mimu hub` is this class; tests and benchmarks start it
// in-process on port 0.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/acquisition/sim_chain_source.hpp"
#include "mimu/hub/plugins/plugin_service.hpp"
#include "mimu/hub/server/hub_control.hpp"
#include "mimu/hub/server/server.hpp"

namespace mimu::hub {

struct HubOptions {
  std::string source = "sim";             // sim | replay
  SimChainOptions sim;                    // for source "sim"
  std::vector<std::string> replay_files;  // for source "replay"
  bool replay_loop = false;
  PipelineOptions pipeline;                // filter (ekf2), speed
  ServerOptions server;                    // 127.0.0.1:7878
  std::string token;                       // empty: generated
  std::filesystem::path record_dir = ".";  // where record_start's files go
  std::filesystem::path record_file;       // record from the start (empty: not)
  std::vector<std::filesystem::path> plugin_dirs;
  std::size_t max_plugins = ControlOptions{}.max_plugins;  // instances loaded at once
  /// Makes the plugin service (null: the built-in plugins). `mimu hub`
  /// passes the PluginHost here (hub_glue.hpp).
  std::function<std::shared_ptr<PluginService>(const HubOptions&)> plugin_service;
  SinkFactory sink_factory = csv_sink_factory();
  /// A body model (docs/body.md) run live on the nodes (empty: none).
  std::filesystem::path body_model;
};

class Hub {
 public:
  /// Builds the source and the pipeline (throws with a clear message).
  explicit Hub(HubOptions opt);
  ~Hub();
  Hub(const Hub&) = delete;
  Hub& operator=(const Hub&) = delete;

  /// Starts acquisition and the server.
  void start();
  void stop();

  std::uint16_t port() const { return server_->port(); }
  const std::string& token() const { return token_; }
  Pipeline& pipeline() { return *pipeline_; }
  HubControl& control() { return *control_; }
  Server& server() { return *server_; }
  /// The simulated chain, when that is the source (fault injection in tests).
  SimChainSource* sim_source() { return sim_; }

 private:
  HubOptions opt_;
  std::string token_;
  SimChainSource* sim_ = nullptr;
  std::unique_ptr<Pipeline> pipeline_;
  std::shared_ptr<PluginService> plugins_;
  std::unique_ptr<HubControl> control_;
  std::unique_ptr<Server> server_;
  bool stopped_ = false;
};

}  // namespace mimu::hub
