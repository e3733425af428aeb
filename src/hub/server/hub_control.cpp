#include "mimu/hub/server/hub_control.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "mimu/fusion/registry.hpp"
#include "mimu/hub/recording/csv_frame_sink.hpp"
#include "mimu/hub/server/token.hpp"
#include "mimu/io/recording_writer.hpp"

namespace mimu::hub {

namespace {

using nlohmann::json;

const json& field(const json& body, const char* name) {
  const auto it = body.find(name);
  if (it == body.end()) throw std::invalid_argument(std::string("missing field '") + name + "'");
  return *it;
}

std::size_t node_index(const json& body, std::size_t count) {
  const json& n = field(body, "node");
  if (!n.is_number_unsigned() || n.get<std::uint64_t>() >= count)
    throw std::invalid_argument("field 'node' must be a node index below " + std::to_string(count));
  return static_cast<std::size_t>(n.get<std::uint64_t>());
}

// An optional duration field in seconds.
double seconds(const json& body, const char* name, double fallback) {
  const auto it = body.find(name);
  if (it == body.end()) return fallback;
  if (!it->is_number() || !std::isfinite(it->get<double>()))
    throw std::invalid_argument(std::string("field '") + name + "' must be a number (s)");
  return it->get<double>();
}

// A file name a client may choose for a recording: one plain component.
std::string record_name(const json& body) {
  const json& f = field(body, "file");
  if (!f.is_string()) throw std::invalid_argument("field 'file' must be a string");
  const std::string s = f.get<std::string>();
  const bool control_char = std::any_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u < 0x20 || u == 0x7f;  // NUL would cut the name the system sees
  });
  if (s.empty() || s.size() > 128 || control_char || s.find('/') != std::string::npos ||
      s.find('\\') != std::string::npos || s.find("..") != std::string::npos || s[0] == '.')
    throw std::invalid_argument(
        "field 'file': a plain file name (no control characters), created in the hub's "
        "recording folder");
  return s;
}

// Creates `path` for a client's recording: it must not exist yet (no
// overwriting) and must not be a symlink (O_EXCL refuses both, even a
// dangling link). The sink then opens this empty file.
void create_exclusive(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (fd < 0) {
    if (errno == EEXIST)
      throw std::runtime_error("field 'file': '" + path.filename().string() +
                               "' exists already; a recording never overwrites a file");
    throw std::runtime_error(path.string() + ": cannot create: " + std::strerror(errno));
  }
  ::close(fd);
}

json calibration_to_json(const sensor::NodeCalibration& c) {
  return json::parse(io::calibration_json(c));
}

sensor::NodeCalibration calibration_from_json(const json& j) {
  // The calibration reader takes a file: reuse it so that the checks are the same.
  const auto dir = std::filesystem::temp_directory_path();
  const auto path = dir / ("mimu_hub_calibration_" + generate_token() + ".json");
  {
    std::FILE* f = std::fopen(path.c_str(), "w");
    if (!f) throw std::runtime_error("cannot write a temporary calibration file");
    const std::string s = j.dump();
    std::fwrite(s.data(), 1, s.size(), f);
    std::fclose(f);
  }
  try {
    auto c = sensor::read_calibration_json(path.string());
    std::filesystem::remove(path);
    return c;
  } catch (...) {
    std::filesystem::remove(path);
    throw;
  }
}

}  // namespace

SinkFactory csv_sink_factory() {
  return [](const std::filesystem::path& p,
            const std::vector<NodeInfo>&) -> std::unique_ptr<FrameSink> {
    if (p.extension() != ".csv")
      throw std::runtime_error(p.string() + ": this hub records CSV (.csv) only");
    return std::make_unique<CsvFrameSink>(p);
  };
}

HubControl::HubControl(Pipeline& pipeline, std::shared_ptr<PluginService> plugins,
                       ControlOptions opt)
    : pipeline_(pipeline), plugins_(std::move(plugins)), opt_(std::move(opt)) {
  if (plugins_) pipeline_.set_stage(plugins_->stage());
}

HubControl::~HubControl() {
  try {
    stop_recording();
  } catch (...) {
  }
  // Their workers use the pipeline: they go before it does.
  if (body_) pipeline_.remove_consumer(body_.get());
  if (magcal_) pipeline_.remove_consumer(magcal_.get());
}

void HubControl::set_live_body(std::shared_ptr<LiveBody> body) {
  if (body_) pipeline_.remove_consumer(body_.get());
  body_ = std::move(body);
  if (body_) pipeline_.add_consumer(body_);
}

void HubControl::set_mag_calibration(std::shared_ptr<LiveMagCalibration> m) {
  if (magcal_) pipeline_.remove_consumer(magcal_.get());
  magcal_ = std::move(m);
  if (magcal_) pipeline_.add_consumer(magcal_);
}

bool HubControl::check_token(std::string_view token) const {
  return !opt_.token.empty() && tokens_equal(token, opt_.token);
}

json HubControl::handle(const proto::Request& r, bool authorized) {
  json reply;
  try {
    if (!authorized) {
      const auto t = r.body.find("token");
      authorized = t != r.body.end() && t->is_string() && check_token(t->get<std::string>());
    }
    if (proto::op_needs_token(r.op) && !authorized) {
      reply = {{"ok", false},
               {"error", "'" + r.op + "' changes the hub: it needs the hub's token"}};
    } else {
      reply = dispatch(r);
      reply["ok"] = true;
    }
  } catch (const json::exception& e) {
    reply = {{"ok", false}, {"error", std::string("bad field type: ") + e.what()}};
  } catch (const std::exception& e) {
    reply = {{"ok", false}, {"error", e.what()}};
  }
  reply["id"] = r.id;
  reply["op"] = r.op;
  return reply;
}

json HubControl::dispatch(const proto::Request& r) {
  const json& b = r.body;
  if (r.op == "ping") return json::object();
  if (r.op == "status") return status_json();
  if (r.op == "list_nodes") return {{"nodes", nodes_json()}};
  if (r.op == "start" || r.op == "stop") {
    pipeline_.set_running(r.op == "start");
    return {{"running", r.op == "start"}};
  }
  if (r.op == "set_rate") {
    const json& hz = field(b, "rate");
    if (!hz.is_number()) throw std::invalid_argument("field 'rate' must be a number (Hz)");
    pipeline_.set_rate(hz.get<double>());
    return {{"rate", hz}, {"applied", wait_applied()}};
  }
  if (r.op == "set_filter") {
    const json& f = field(b, "filter");
    if (!f.is_string()) throw std::invalid_argument("field 'filter' must be a string");
    json params = b.value("params", json::object());
    if (!params.is_object()) throw std::invalid_argument("field 'params' must be an object");
    pipeline_.set_filter(f.get<std::string>(), params);
    if (body_) body_->set_filter(f.get<std::string>());
    return {{"filter", f}, {"applied", wait_applied()}};
  }
  if (r.op == "get_calibration") {
    const std::size_t n = node_index(b, pipeline_.nodes().size());
    return {{"node", n}, {"calibration", calibration_to_json(pipeline_.calibration(n))}};
  }
  if (r.op == "set_calibration") {
    const std::size_t n = node_index(b, pipeline_.nodes().size());
    const json& c = field(b, "calibration");
    if (!c.is_object()) throw std::invalid_argument("field 'calibration' must be an object");
    pipeline_.set_calibration(n, calibration_from_json(c));
    return {{"node", n}};
  }
  if (r.op == "record_start") {
    const std::filesystem::path path = opt_.record_dir / record_name(b);
    {
      std::lock_guard lock(record_mutex_);
      if (recording_) throw std::runtime_error("already recording to " + record_path_.string());
    }
    create_exclusive(path);
    try {
      return start_recording(path);
    } catch (...) {
      std::error_code ec;
      std::filesystem::remove(path, ec);  // the empty file this request created
      throw;
    }
  }
  if (r.op == "record_stop") return stop_recording();
  if (r.op == "mag_calibrate") {
    if (!magcal_) throw std::runtime_error("this hub runs no magnetometer calibration");
    const json& a = field(b, "action");
    if (!a.is_string()) throw std::invalid_argument("field 'action' must be a string");
    const std::string action = a.get<std::string>();
    if (action == "start") return magcal_->start(node_index(b, pipeline_.nodes().size()));
    if (action == "stop") return magcal_->stop();
    if (action == "cancel") return magcal_->cancel();
    throw std::invalid_argument("field 'action' must be start, stop or cancel");
  }
  if (r.op == "body" || r.op == "body_calibrate" || r.op == "heading_reset") {
    if (!body_)
      throw std::runtime_error("this hub runs no body model (mimu hub --body-model FILE)");
    if (r.op == "body_calibrate")
      return body_->start_calibration(seconds(b, "static_s", 3.0), seconds(b, "functional_s", 6.0));
    if (r.op == "heading_reset") {
      std::optional<double> target;
      if (const auto t = b.find("target_deg"); t != b.end()) {
        if (!t->is_number() || !std::isfinite(t->get<double>()))
          throw std::invalid_argument("field 'target_deg' must be a number (degrees)");
        target = t->get<double>() * M_PI / 180.0;
      }
      return body_->reset_heading(target);
    }
    json out = body_->status();
    out["pose"] = body_->latest();
    if (b.value("calibration", false)) out["calibration_file"] = body_->calibration_json();
    return out;
  }
  if (r.op.rfind("plugin_", 0) == 0) {
    if (!plugins_) throw std::runtime_error("this hub runs no plugins");
    if (r.op == "plugin_list") return {{"plugins", plugins_->list()}};
    if (r.op == "plugin_available") return {{"available", plugins_->available()}};
    // The instance is "plugin": "id" is the request's own id.
    const json& name = field(b, r.op == "plugin_load" ? "name" : "plugin");
    if (!name.is_string()) throw std::invalid_argument("plugin name/id must be a string");
    if (r.op == "plugin_load") {
      json config = b.value("config", json::object());
      if (!config.is_object()) throw std::invalid_argument("field 'config' must be an object");
      const std::size_t loaded = plugins_->list().size();
      if (loaded >= opt_.max_plugins)
        throw std::runtime_error("plugin_load refused: " + std::to_string(loaded) +
                                 " plugin instances are loaded, the hub's limit (--max-plugins); "
                                 "unload one first");
      const auto st = pipeline_.status();
      return {{"plugin", plugins_->load(name.get<std::string>(), config, pipeline_.nodes().size(),
                                        st.rate_hz)}};
    }
    plugins_->unload(name.get<std::string>());
    return {{"plugin", name}};
  }
  // subscribe / unsubscribe belong to a connection; the server answers them.
  throw std::invalid_argument("'" + r.op + "' is not a request of this channel");
}

// A change is applied at the start of the next tick: the reply waits for
// the second tick from now (the current one may have started before the
// change), so that a `status` right after it shows the new values. A
// stopped hub applies it when it starts again ("applied": false).
bool HubControl::wait_applied() {
  const PipelineStatus s = pipeline_.status();
  if (!s.running || s.ended) return false;
  return pipeline_.wait_for_ticks(s.ticks + 2, opt_.apply_wait);
}

json HubControl::start_recording(const std::filesystem::path& path) {
  std::lock_guard lock(record_mutex_);
  if (recording_) throw std::runtime_error("already recording to " + record_path_.string());
  auto sink = opt_.sink_factory(path, pipeline_.nodes());
  recording_ = std::make_shared<QueuedSink>(std::move(sink), opt_.record_queue_frames);
  record_path_ = path;
  pipeline_.add_consumer(recording_);
  return {{"file", path.string()}};
}

json HubControl::stop_recording() {
  std::shared_ptr<QueuedSink> rec;
  std::filesystem::path path;
  {
    std::lock_guard lock(record_mutex_);
    if (!recording_) throw std::runtime_error("not recording");
    rec = std::move(recording_);
    path = record_path_;
  }
  pipeline_.remove_consumer(rec.get());
  rec->close();
  json out = {
      {"file", path.string()}, {"frames", rec->frames_written()}, {"dropped", rec->dropped()}};
  if (!rec->error().empty()) out["error"] = rec->error();
  return out;
}

json HubControl::nodes_json() const {
  json a = json::array();
  const auto nodes = pipeline_.nodes();
  for (std::size_t i = 0; i < nodes.size(); ++i)
    a.push_back({{"index", i},
                 {"name", nodes[i].name},
                 {"model", nodes[i].model},
                 {"serial", nodes[i].serial}});
  return a;
}

json HubControl::status_json() const {
  const PipelineStatus s = pipeline_.status();
  json nodes = json::array();
  const auto info = pipeline_.nodes();
  for (std::size_t i = 0; i < s.nodes.size(); ++i) {
    const auto& c = s.nodes[i];
    nodes.push_back({{"index", i},
                     {"name", info[i].name},
                     {"ok", c.ok},
                     {"missing", c.missing},
                     {"late", c.late},
                     {"corrupt", c.corrupt},
                     {"dropouts", c.dropouts},
                     {"returns", c.returns},
                     {"clock_offset_ns", c.clock_offset_ns},
                     {"clock_drift_ppm", c.clock_drift_ppm},
                     {"clock_residual_ns", c.clock_residual_ns},
                     {"present", c.present}});
  }
  json j = {{"running", s.running},
            {"ended", s.ended},
            {"ticks", s.ticks},
            {"rate_hz", s.rate_hz},
            {"rates", rate_presets()},
            {"filter", s.filter},
            {"filters", fusion::filter_names()},
            {"late_ticks", s.late_ticks},
            {"max_lag_ms", s.max_lag_ms},
            {"mean_tick_work_us", s.mean_tick_work_us},
            {"nodes", nodes},
            {"plugin_failures", s.stage_failures}};
  {
    std::lock_guard lock(record_mutex_);
    j["recording"] = recording_ ? json{{"active", true},
                                       {"file", record_path_.string()},
                                       {"frames", recording_->frames_written()},
                                       {"dropped", recording_->dropped()},
                                       {"error", recording_->error()}}
                                : json{{"active", false}};
  }
  if (plugins_) j["plugins"] = plugins_->list();
  if (body_) j["body"] = body_->status()["calibration"];
  if (magcal_) j["mag_calibration"] = magcal_->status();
  if (server_status_) j["server"] = server_status_();
  return j;
}

}  // namespace mimu::hub
