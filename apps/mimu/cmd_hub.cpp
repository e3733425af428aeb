// mimu hub: the hub. A simulated 7-node lower-body chain at 1 kHz
// by default, EKF#2 per node, served on 127.0.0.1:7878 (binary protocol and
// HTTP Web API on the same port); `--watch` connects a real client and
// prints what it receives; `mimu hub bench` measures latency and capacity.
#include <fmt/format.h>

#include <filesystem>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <thread>

#include "commands.hpp"
#include "mimu/hub/acquisition/queued_sink.hpp"
#include "mimu/hub/hub.hpp"
#include "mimu/hub/hub_glue.hpp"
#include "mimu/hub/server/hub_client.hpp"
#include "mimu/hub/server/token.hpp"
#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"
#include "mimu/net/hub_publisher.hpp"

#ifdef MIMU_HAVE_BENCH
#include "hub_bench.hpp"
#endif

namespace mimu::cli {

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) {
  g_stop = true;
}

struct HubArgs {
  std::string source = "sim";
  std::vector<std::string> replay;
  int nodes = 7;
  double rate = 1000;
  bool rate_given = false;
  std::string filter = "robust";
  std::string params_file;
  std::string address = "127.0.0.1";
  int port = 7878;
  std::string token_file;
  std::vector<std::string> plugin_dirs;
  std::string record;
  std::string record_dir = ".";
  std::string web_dir;
  std::string body_model;
  double duration = 0;
  double speed = 1;
  bool loop = false;
  bool watch = false;
  std::uint64_t seed = 1;
  double sim_loop = 20;
  std::size_t queue = 256;
  std::size_t max_connections = 256;
  std::size_t max_plugins = mimu::hub::ControlOptions{}.max_plugins;
  double idle_timeout = 60;
  std::vector<std::string> allow_hosts;
  int realtime = 0;
  std::string mqtt;  // broker HOST:PORT to publish orientations to
  std::string mqtt_user, mqtt_password_file, mqtt_ca, mqtt_cert, mqtt_key;
  std::string hub_id = "hub";
  std::string sync_master;  // follow this hub's clock (over the broker)
  bool sync_serve = false;  // answer other hubs' clock-sync requests
};

/// The --watch client: a real TCP client of the hub that prints, once per
/// second, the last orientation of every node, the rate it receives and drops.
struct Watcher {
  std::vector<bool> seen;
  std::uint64_t messages = 0, dropped = 0;
  std::string error;

  void run(std::uint16_t port, std::size_t nodes, const std::atomic<bool>& stop) {
    try {
      hub::ClientOptions co;
      co.port = port;
      co.name = "mimu hub --watch";
      hub::HubClient c(co);
      c.subscribe("orientation");
      seen.assign(nodes, false);
      std::vector<std::array<float, 4>> last(nodes, {1, 0, 0, 0});
      std::vector<std::string> names;
      for (const auto& n : c.hello()["nodes"]) names.push_back(n.value("name", "?"));
      auto next_print = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      std::uint64_t in_second = 0;
      std::vector<double> lat;
      while (!stop) {
        auto m = c.next(std::chrono::milliseconds(50));
        if (m && m->type == hub::proto::MsgType::kData) {
          const auto d = hub::proto::decode_data(m->payload);
          const std::int64_t now = hub::hub_now_ns();
          for (const auto& n : d.nodes)
            if (n.index < nodes && n.fresh) {
              seen[n.index] = true;
              last[n.index] = {n.v[0], n.v[1], n.v[2], n.v[3]};
            }
          if (!d.nodes.empty())
            lat.push_back(static_cast<double>(now - d.nodes[0].receive_time_ns) * 1e-3);
          dropped = d.dropped;
          ++messages;
          ++in_second;
        }
        if (std::chrono::steady_clock::now() >= next_print) {
          next_print += std::chrono::seconds(1);
          std::sort(lat.begin(), lat.end());
          const double p50 = lat.empty() ? 0 : lat[lat.size() / 2];
          fmt::print(
              "watch: {} frames/s, dropped {}, latency p50 {:.0f} us (q = [w x y z]: sensor "
              "frame to ENU)\n",
              in_second, dropped, p50);
          // Quaternions and the tilt of each sensor's z axis from the
          // vertical: both continuous in every pose. (ZXY Euler angles are
          // singular at pitch +-90 deg, where a thigh sensor hangs.)
          for (std::size_t i = 0; i < nodes; ++i) {
            const Eigen::Vector4d q(last[i][0], last[i][1], last[i][2], last[i][3]);
            const Eigen::Vector3d z = math::rotate<double>(q, Eigen::Vector3d::UnitZ());
            const double tilt = std::acos(std::clamp(z.z(), -1.0, 1.0)) * math::kDegPerRad;
            fmt::print("  {:<12} q=[{:+.3f} {:+.3f} {:+.3f} {:+.3f}]  z tilt {:5.1f} deg\n",
                       i < names.size() ? names[i] : std::to_string(i), q[0], q[1], q[2], q[3],
                       tilt);
          }
          std::fflush(stdout);
          in_second = 0;
          lat.clear();
        }
      }
    } catch (const std::exception& e) {
      error = e.what();
    }
  }
};

int run_hub(const HubArgs& a) {
  // Before anything is opened: SIGINT, SIGTERM and SIGHUP (a closed
  // terminal) all stop the hub the same way, flushing and closing the
  // recording; a peer that vanishes mid-write is an error, not a SIGPIPE.
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGHUP, on_signal);
  std::signal(SIGPIPE, SIG_IGN);
  hub::HubOptions o;
  o.plugin_service = hub::plugin_host_service;
  o.sink_factory = hub::hdf5_or_csv_sink_factory();
  o.source = a.source;
  if (!a.replay.empty()) o.source = "replay";
  o.replay_files = a.replay;
  o.replay_loop = a.loop;
  o.sim.nodes = a.nodes;
  o.sim.rate_hz = o.source == "replay" && !a.rate_given ? 0.0 : a.rate;
  o.sim.seed = a.seed;
  o.sim.loop_s = a.sim_loop;
  o.pipeline.filter = a.filter;
  if (!a.params_file.empty()) o.pipeline.filter_params = read_json_file(a.params_file);
  o.pipeline.speed = a.speed;
  o.pipeline.realtime_priority = a.realtime;
  o.server.realtime_priority = a.realtime;
  o.server.address = a.address;
  if (a.port < 0 || a.port > 65535) throw std::invalid_argument("--port: 0 to 65535");
  o.server.port = static_cast<std::uint16_t>(a.port);
  o.server.client_queue_frames = a.queue;
  if (a.max_connections < 1) throw std::invalid_argument("--max-connections: at least 1");
  o.server.max_connections = a.max_connections;
  o.max_plugins = a.max_plugins;
  if (!(a.idle_timeout >= 0)) throw std::invalid_argument("--idle-timeout: seconds, 0 or more");
  o.server.idle_timeout_s = a.idle_timeout;
  o.server.allowed_hosts = a.allow_hosts;
  o.server.web_dir = a.web_dir;
  // Without --web-dir: the page the build bundled (web/, docs/web.md), if any.
  if (a.web_dir.empty() && std::filesystem::is_regular_file(MIMU_DEFAULT_WEB_DIR "/index.html"))
    o.server.web_dir = MIMU_DEFAULT_WEB_DIR;
  if (!a.token_file.empty()) o.token = hub::read_token_file(a.token_file);
  o.record_dir = a.record_dir;
  o.record_file = a.record;
  // Without --body-model: the simulated suit runs the lower-body model its
  // node names come from; a real chain runs none until one is named.
  if (a.body_model.empty() && o.source == "sim" && o.sim.nodes >= 7)
    o.body_model = MIMU_BODY_MODEL_DIR "/lower_body.json";
  else if (a.body_model != "none")
    o.body_model = a.body_model;
  for (const auto& d : a.plugin_dirs) o.plugin_dirs.emplace_back(d);
  // Without --plugin-dir: the build's own plugins (tremor, cadence, joint_angles).
  if (a.plugin_dirs.empty() && std::filesystem::is_directory(MIMU_DEFAULT_PLUGIN_DIR))
    o.plugin_dirs.emplace_back(MIMU_DEFAULT_PLUGIN_DIR);
  if (o.source == "sim")
    fmt::print("mimu hub: simulating {} node(s) of the lower-body '{}' scenario...\n", a.nodes,
               o.sim.scenario);
  std::fflush(stdout);

  hub::Hub h(o);
  const auto nodes = h.pipeline().nodes();
  // Past one machine (docs/mqtt.md): publish to a broker behind the hub's
  // own bounded queue; optionally serve or follow a master hub's clock.
  std::unique_ptr<net::SyncMaster> sync_master;
  std::shared_ptr<net::SyncFollower> sync_follower;
  std::shared_ptr<hub::QueuedSink> mqtt_sink;
  const net::MqttFrameSink* mqtt_raw = nullptr;  // owned by mqtt_sink
  std::string publishing;
  if (!a.mqtt.empty()) {
    net::BrokerAddress broker = net::BrokerAddress::parse(a.mqtt);
    net::add_credentials(broker, a.mqtt_user, a.mqtt_password_file, a.mqtt_ca, a.mqtt_cert,
                         a.mqtt_key);
    if (a.sync_serve)
      sync_master = std::make_unique<net::SyncMaster>(broker, a.hub_id, net::steady_clock_ns());
    if (!a.sync_master.empty()) {
      sync_follower = std::make_shared<net::SyncFollower>(broker, a.hub_id, a.sync_master,
                                                          net::steady_clock_ns());
      if (!sync_follower->wait_ready(std::chrono::seconds(5)))
        throw std::runtime_error(
            fmt::format("mimu hub: no clock-sync replies from master hub '{}' via {} within 5 s",
                        a.sync_master, broker.to_string()));
    }
    net::PublisherOptions po;
    po.hub_id = a.hub_id;
    po.broker = broker;
    for (const auto& n : nodes) po.node_names.push_back(n.name);
    auto mqtt = std::make_unique<net::MqttFrameSink>(po, sync_follower);
    mqtt_raw = mqtt.get();
    mqtt_sink = std::make_shared<hub::QueuedSink>(std::move(mqtt), 4000);
    h.pipeline().add_consumer(mqtt_sink);
    publishing = fmt::format(
        "publishing to mqtt://{} as mimu/v1/{}/orientation{}", broker.to_string(), a.hub_id,
        sync_follower ? fmt::format(" on hub {}'s clock", a.sync_master) : std::string());
  }
  h.start();  // after the broker sink, so that it publishes from tick 0
  fmt::print("mimu hub: {} nodes ({}), {:.0f} Hz, filter {}, listening on {}:{}\n", nodes.size(),
             o.source, h.pipeline().status().rate_hz, a.filter, a.address, h.port());
  fmt::print("token: {}{}\n", h.token(), a.token_file.empty() ? " (generated)" : " (from file)");
  if (!o.server.web_dir.empty())
    // The token after '#': browsers never send the fragment, and the page
    // removes it from the address bar at once.
    fmt::print("web page: http://{}:{}/#token={}\n",
               a.address == "0.0.0.0" || a.address == "::" ? "127.0.0.1" : a.address, h.port(),
               h.token());
  if (!a.record.empty()) fmt::print("recording to {}\n", a.record);
  if (!publishing.empty()) fmt::print("{}\n", publishing);

  std::fflush(stdout);

  std::atomic<bool> watch_stop{false};
  Watcher watcher;
  std::thread watch_thread;
  if (a.watch) watch_thread = std::thread([&] { watcher.run(h.port(), nodes.size(), watch_stop); });
  const auto t0 = std::chrono::steady_clock::now();
  while (!g_stop) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (a.duration > 0 &&
        std::chrono::steady_clock::now() - t0 >= std::chrono::duration<double>(a.duration))
      break;
    if (h.pipeline().status().ended && !a.watch) break;
  }
  watch_stop = true;
  if (watch_thread.joinable()) watch_thread.join();
  const nlohmann::json st = h.control().status_json();
  if (mqtt_sink) h.pipeline().remove_consumer(mqtt_sink.get());
  h.stop();
  if (mqtt_sink) {
    mqtt_sink->close();
    const std::uint64_t lost = mqtt_raw ? mqtt_raw->frames_lost() : 0;
    fmt::print(
        "published {} frames to the broker ({} dropped in the hub's queue, {} lost while the "
        "broker was away)\n",
        mqtt_sink->frames_written() - lost, mqtt_sink->dropped(), lost);
  }
  fmt::print(
      "mimu hub: stopped after {} ticks ({} late: started more than one period after their "
      "deadline, none lost), max tick lag {:.2f} ms, mean work {:.1f} us per tick\n",
      st["ticks"].get<std::uint64_t>(), st["late_ticks"].get<std::uint64_t>(),
      st["max_lag_ms"].get<double>(), st["mean_tick_work_us"].get<double>());
  if (st["recording"].value("active", false))
    fmt::print("recorded {} frames to {} ({} dropped)\n",
               st["recording"]["frames"].get<std::uint64_t>(), a.record,
               st["recording"]["dropped"].get<std::uint64_t>());
  if (a.watch) {
    if (!watcher.error.empty()) {
      fmt::print(stderr, "mimu hub --watch: {}\n", watcher.error);
      return 1;
    }
    const auto n_seen = std::count(watcher.seen.begin(), watcher.seen.end(), true);
    fmt::print("watch: received {} frames, {} dropped, saw {}/{} nodes\n", watcher.messages,
               watcher.dropped, n_seen, nodes.size());
    if (static_cast<std::size_t>(n_seen) != nodes.size()) return 1;
  }
  return 0;
}

}  // namespace

void add_hub_command(CLI::App& app) {
  auto a = std::make_shared<HubArgs>();
  CLI::App* cmd = app.add_subcommand(
      "hub", "Run the hub: acquire, calibrate, fuse, record and serve over TCP (docs/hub.md)");
  cmd->add_option("--source", a->source,
                  "Node source: sim | registers (the simulated chain read through the real "
                  "drivers from simulated register maps; plays --sim-loop seconds once) | replay")
      ->check(CLI::IsMember({"sim", "registers", "replay"}))
      ->capture_default_str();
  cmd->add_option("--replay", a->replay,
                  "Recordings to replay, one per node (implies --source replay)");
  cmd->add_option("--nodes", a->nodes, "Simulated nodes (segments repeat after 7)")
      ->capture_default_str();
  cmd->add_option("--rate", a->rate, "Node rate preset: 100, 200, 500, 1000 Hz")
      ->each([a](const std::string&) { a->rate_given = true; })
      ->capture_default_str();
  cmd->add_option("--filter", a->filter, "Filter per node (robust, ekf2, ekf1, madgwick, mahony)")
      ->capture_default_str();
  cmd->add_option("--params", a->params_file, "Filter parameters (JSON)");
  cmd->add_option("--address", a->address, "Listen address (127.0.0.1: this machine only)")
      ->capture_default_str();
  cmd->add_option("--port", a->port, "TCP port (0: any free port)")->capture_default_str();
  cmd->add_option("--token-file", a->token_file, "Read the access token from this file");
  cmd->add_option("--plugin-dir", a->plugin_dirs,
                  "Folders plugins may be loaded from (default: the build's plugins folder)");
  cmd->add_option("--record", a->record,
                  "Record every frame to this file from the start (.hdf5 or .csv)");
  cmd->add_option("--mqtt", a->mqtt, "Publish orientations to this MQTT broker (HOST:PORT)");
  cmd->add_option("--mqtt-user", a->mqtt_user, "Log in to the broker as this user");
  cmd->add_option("--mqtt-password-file", a->mqtt_password_file,
                  "The broker password: the first line of this file");
  cmd->add_option("--mqtt-ca", a->mqtt_ca, "TLS to the broker: its CA certificate (PEM)");
  cmd->add_option("--mqtt-cert", a->mqtt_cert, "TLS client certificate (PEM)");
  cmd->add_option("--mqtt-key", a->mqtt_key, "TLS client key (PEM)");
  cmd->add_option("--hub-id", a->hub_id, "This hub's id in the broker's topics")
      ->capture_default_str();
  cmd->add_option("--sync-master", a->sync_master,
                  "Stamp frames on this master hub's clock (estimated over the broker)");
  cmd->add_flag("--sync-serve", a->sync_serve, "Be a clock master for other hubs");
  cmd->add_option("--record-dir", a->record_dir, "Folder for recordings clients start")
      ->capture_default_str();
  cmd->add_option("--body-model", a->body_model,
                  "Run this body model live (docs/body.md; 'none': no body; default: "
                  "config/body/lower_body.json with the simulated suit)");
  cmd->add_option("--web-dir", a->web_dir,
                  "Serve static files from this folder under / (default: the build's web page)");
  cmd->add_option("--duration", a->duration, "Stop after S seconds (0: until SIGINT/SIGTERM)");
  cmd->add_option("--speed", a->speed, "Replay speed (1 real time, 0 as fast as possible)")
      ->capture_default_str();
  cmd->add_flag("--loop", a->loop, "Replay in a loop");
  cmd->add_flag("--watch", a->watch,
                "Connect a client, print the orientations it receives once per second; exit "
                "non-zero unless every node was seen");
  cmd->add_option("--seed", a->seed, "Simulation seed")->capture_default_str();
  cmd->add_option("--sim-loop", a->sim_loop, "Seconds of simulated walk played in a loop")
      ->capture_default_str();
  cmd->add_option("--realtime", a->realtime,
                  "SCHED_FIFO priority of acquisition and I/O threads (0: normal scheduling)")
      ->capture_default_str();
  cmd->add_option("--client-queue", a->queue, "Frames queued per client before its oldest go")
      ->capture_default_str();
  cmd->add_option("--max-connections", a->max_connections,
                  "Open connections of every kind (protocol, HTTP, SSE) together")
      ->capture_default_str();
  cmd->add_option("--max-plugins", a->max_plugins,
                  "Plugin instances loaded at once (each runs every frame in its own process)")
      ->capture_default_str();
  cmd->add_option("--idle-timeout", a->idle_timeout,
                  "Seconds after which a connection that neither asks nor subscribes is closed "
                  "(0: never)")
      ->capture_default_str();
  cmd->add_option("--allow-host", a->allow_hosts,
                  "A Host name the Web API answers besides 127.0.0.1 and localhost (repeatable)");

#ifdef MIMU_HAVE_BENCH
  auto lat = std::make_shared<bench::HubLatencyOptions>();
  auto cap = std::make_shared<bench::HubCapacityOptions>();
  auto which = std::make_shared<std::string>("all");
  CLI::App* b = cmd->add_subcommand(
      "bench", "Latency (p50/p99, 7 nodes x 1 kHz, 4 clients) and capacity (nodes per core)");
  b->add_option("--what", *which, "latency | capacity | all")
      ->check(CLI::IsMember({"latency", "capacity", "all"}))
      ->capture_default_str();
  b->add_option("--runs", lat->runs, "Latency runs (medians are reported)")->capture_default_str();
  b->add_option("--seconds", lat->seconds, "Seconds per latency run")->capture_default_str();
  b->add_option("--clients", lat->clients, "Clients in the latency runs")->capture_default_str();
  b->add_option("--nodes", lat->nodes, "Nodes in the latency runs")->capture_default_str();
  b->add_option("--probe-seconds", cap->seconds, "Seconds per capacity probe")
      ->capture_default_str();
  b->add_option("--cpu", cap->cpu, "Core the capacity probes are pinned to (-1: none)")
      ->capture_default_str();
  b->add_option("--max-nodes", cap->hi, "Upper end of the capacity search")->capture_default_str();
  b->add_option("--filter", lat->filter, "Filter")->capture_default_str();
  b->add_option("--realtime", lat->realtime_priority,
                "SCHED_FIFO priority of the hub's and clients' threads (0: normal)")
      ->capture_default_str();
  b->callback([=] {
    cap->filter = lat->filter;
    cap->realtime_priority = lat->realtime_priority;
    const int rc = bench::run_hub_bench(*lat, *cap, *which != "capacity", *which != "latency");
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
#endif

  cmd->callback([a, cmd] {
    for (const auto* sub : cmd->get_subcommands())
      if (sub->parsed()) return;  // `mimu hub bench` ran instead
    const int rc = run_hub(*a);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace mimu::cli
