// The hub's control requests, one handler for the binary protocol and the
// HTTP Web API alike: status, nodes, start/stop, rate, filter, calibration,
// recording and plugins (docs/protocol.md lists them with their fields).
// A request arrives as parsed JSON and leaves as a JSON reply; every error
// is a reply {"ok": false, "error": "..."}, never an exception.
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>

#include "mimu/hub/acquisition/frame_sink.hpp"
#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/acquisition/queued_sink.hpp"
#include "mimu/hub/plugins/plugin_service.hpp"
#include "mimu/hub/server/live_body.hpp"
#include "mimu/hub/server/live_mag_calibration.hpp"
#include "mimu/hub/server/protocol.hpp"

namespace mimu::hub {

/// Makes the recorder for a file (the CSV sink by default; `mimu hub` passes
/// one that picks the HDF5 Recorder for .hdf5 names, hub_glue.hpp).
using SinkFactory = std::function<std::unique_ptr<FrameSink>(const std::filesystem::path&,
                                                             const std::vector<NodeInfo>&)>;
SinkFactory csv_sink_factory();

struct ControlOptions {
  std::string token;
  std::filesystem::path record_dir = ".";  // where record_start's file names go
  std::size_t record_queue_frames = 4000;  // 4 s at 1 kHz of slack for a slow disk
  SinkFactory sink_factory = csv_sink_factory();
  /// How long the reply to set_rate or set_filter waits for the change to
  /// take effect (two ticks: 20 ms at 100 Hz), so that a status right after
  /// it shows the new values; past it the reply says "applied": false.
  std::chrono::milliseconds apply_wait{250};
  /// Plugin instances loaded at once: each runs every frame (a host
  /// process per instance for the PluginHost), so a client with the token
  /// must not be able to load without end.
  std::size_t max_plugins = 16;
};

class HubControl {
 public:
  HubControl(Pipeline& pipeline, std::shared_ptr<PluginService> plugins, ControlOptions opt);
  ~HubControl();

  /// Answers one request. `authorized`: the connection presented the token.
  nlohmann::json handle(const proto::Request& request, bool authorized);
  bool check_token(std::string_view token) const;

  /// Starts recording to `path` (an operator's path: not checked against
  /// record_dir). Throws std::runtime_error.
  nlohmann::json start_recording(const std::filesystem::path& path);
  nlohmann::json stop_recording();
  /// True while a recording runs.
  bool recording() const {
    std::lock_guard lock(record_mutex_);
    return recording_ != nullptr;
  }
  nlohmann::json status_json() const;
  nlohmann::json nodes_json() const;

  /// Extra status from the server (clients, drops); set once before serving.
  void set_server_status(std::function<nlohmann::json()> f) { server_status_ = std::move(f); }
  /// The live body model (null: none); set once before serving. It is added
  /// to the pipeline's consumers here.
  void set_live_body(std::shared_ptr<LiveBody> body);
  const LiveBody* live_body() const { return body_.get(); }
  /// The live magnetometer calibration (null: none); set once before serving.
  void set_mag_calibration(std::shared_ptr<LiveMagCalibration> m);

 private:
  nlohmann::json dispatch(const proto::Request& r);
  bool wait_applied();

  Pipeline& pipeline_;
  std::shared_ptr<PluginService> plugins_;
  ControlOptions opt_;
  std::function<nlohmann::json()> server_status_;
  std::shared_ptr<LiveBody> body_;
  std::shared_ptr<LiveMagCalibration> magcal_;

  mutable std::mutex record_mutex_;
  std::shared_ptr<QueuedSink> recording_;
  std::filesystem::path record_path_;
};

}  // namespace mimu::hub
