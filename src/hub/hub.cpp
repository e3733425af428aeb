#include "mimu/hub/hub.hpp"

#include <stdexcept>

#include "mimu/hub/acquisition/register_chain_source.hpp"
#include "mimu/hub/acquisition/replay_source.hpp"
#include "mimu/hub/server/token.hpp"

namespace mimu::hub {

Hub::Hub(HubOptions opt) : opt_(std::move(opt)) {
  token_ = opt_.token.empty() ? generate_token() : opt_.token;
  std::unique_ptr<NodeSource> source;
  std::vector<sensor::NodeCalibration> cals;
  if (opt_.source == "sim") {
    auto sim = std::make_unique<SimChainSource>(opt_.sim);
    cals = sim->calibrations();  // each node's own record (Eq. 4-6)
    sim_ = sim.get();
    source = std::move(sim);
  } else if (opt_.source == "replay") {
    ReplayOptions ro;
    ro.files = opt_.replay_files;
    ro.loop = opt_.replay_loop;
    auto rs = std::make_unique<ReplaySource>(ro);
    if (opt_.sim.rate_hz != rs->recording_rate() && rs->supports_rate(opt_.sim.rate_hz) &&
        is_rate_preset(opt_.sim.rate_hz))
      rs->set_rate(opt_.sim.rate_hz);
    source = std::move(rs);
  } else if (opt_.source == "registers") {
    auto rc = std::make_unique<RegisterChainSource>(opt_.sim);
    cals = rc->calibrations();
    source = std::move(rc);
  } else {
    throw std::invalid_argument("source '" + opt_.source + "': use sim, registers or replay");
  }
  pipeline_ = std::make_unique<Pipeline>(std::move(source), cals, opt_.pipeline);
  plugins_ = opt_.plugin_service ? opt_.plugin_service(opt_) : std::make_shared<BuiltinPlugins>();
  ControlOptions co;
  co.token = token_;
  co.record_dir = opt_.record_dir;
  co.sink_factory = opt_.sink_factory;
  co.max_plugins = opt_.max_plugins;
  control_ = std::make_unique<HubControl>(*pipeline_, plugins_, co);
  if (!opt_.body_model.empty()) {
    // The live body's stance tilt correction follows the pipeline's filter
    // (on with the robust filter only, as offline).
    LiveBodyOptions body_options;
    body_options.filter = opt_.pipeline.filter;
    auto body = std::make_shared<LiveBody>(body::read_body_model(opt_.body_model.string()),
                                           pipeline_->nodes(), body_options);
    if (sim_) body->set_cue([sim = sim_](const std::string& cue) { sim->cue_subject(cue); });
    control_->set_live_body(std::move(body));
  }
  auto magcal = std::make_shared<LiveMagCalibration>(*pipeline_, opt_.record_dir);
  if (sim_)
    magcal->set_cue(
        [sim = sim_](std::size_t node, const std::string& cue) { sim->cue_node(node, cue); });
  control_->set_mag_calibration(std::move(magcal));
  server_ = std::make_unique<Server>(*control_, *pipeline_, opt_.server);
}

Hub::~Hub() {
  try {
    stop();
  } catch (...) {
  }
}

void Hub::start() {
  server_->start();  // bind first: a taken port fails before anything runs
  if (!opt_.record_file.empty()) control_->start_recording(opt_.record_file);
  pipeline_->launch();
}

void Hub::stop() {
  if (stopped_) return;
  stopped_ = true;
  server_->stop();
  pipeline_->shutdown();
  try {
    control_->stop_recording();
  } catch (const std::runtime_error&) {  // was not recording
  }
}

}  // namespace mimu::hub
