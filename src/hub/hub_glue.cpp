// The hub core's use of the devices part: the PluginHost behind the hub's
// plugin seam, the HDF5 SWMR Recorder as a recording sink.
#include "mimu/hub/hub_glue.hpp"

#include <filesystem>
#include <memory>
#include <mutex>

#include "mimu/hub/hub.hpp"
#include "mimu/hub/plugins/plugin_host.hpp"
#include "mimu/hub/recording/recorder.hpp"

namespace mimu::hub {

// ---- Plugins: the PluginHost behind the hub's PluginService seam ----------

/// The PluginHost as the hub's plugin service and pipeline stage. Clients
/// name plugins; the host looks for them only in its allowed folders.
class PluginHostService : public PluginService,
                          public FrameStage,
                          public std::enable_shared_from_this<PluginHostService> {
 public:
  explicit PluginHostService(std::vector<std::filesystem::path> dirs) : host_(std::move(dirs)) {}

  nlohmann::json load(const std::string& name, const nlohmann::json& config, std::size_t node_count,
                      double rate_hz) override {
    check_plugin_name(name);  // the host refuses too; refuse before it sees the name
    const PluginInfo i = host_.load(name, config, node_count, rate_hz);
    return {{"id", i.id},
            {"name", i.name},
            {"version", i.version},
            {"description", i.description}};  // never the path: clients do not see the disk
  }
  void unload(const std::string& id) override { host_.unload(id); }
  nlohmann::json list() const override {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& i : host_.list())
      a.push_back({{"id", i.id},
                   {"name", i.name},
                   {"version", i.version},
                   {"crashes", i.crashes},
                   {"hangs", i.hangs},
                   {"restarts", i.restarts},
                   {"frames_skipped", i.frames_skipped}});
    return a;
  }
  std::vector<std::string> available() const override { return host_.available(); }
  std::shared_ptr<FrameStage> stage() override { return shared_from_this(); }

  void process(const Frame& frame, std::vector<ChannelValue>& out,
               std::vector<std::string>& failures) override {
    scratch_.clear();
    host_.process(frame, scratch_, failures);
    for (const auto& d : scratch_) out.push_back({d.plugin_id, d.name, d.node, d.value, d.tick});
  }

 private:
  PluginHost host_;
  std::vector<DerivedValue> scratch_;  // pipeline thread only
};

std::shared_ptr<PluginService> plugin_host_service(const HubOptions& o) {
  return std::make_shared<PluginHostService>(o.plugin_dirs);
}

// ---- Recording: the HDF5 Recorder as a FrameSink ---------------------------

class RecorderSink : public FrameSink {
 public:
  RecorderSink(const std::filesystem::path& path, const std::vector<NodeInfo>& nodes)
      : rec_(RecorderOptions{path, nodes, 1.0, nlohmann::json{{"source", "mimu hub"}}}) {}
  void write(const Frame& f) override { rec_.write(f); }
  void flush() override { rec_.flush(); }
  void close() override { rec_.close(); }
  std::uint64_t frames_written() const override { return rec_.frames_written(); }

 private:
  Recorder rec_;
};

SinkFactory hdf5_or_csv_sink_factory() {
  return [](const std::filesystem::path& p,
            const std::vector<NodeInfo>& nodes) -> std::unique_ptr<FrameSink> {
    const std::string e = p.extension().string();
    if (e == ".h5" || e == ".hdf5") return std::make_unique<RecorderSink>(p, nodes);
    return csv_sink_factory()(p, nodes);
  };
}

}  // namespace mimu::hub
