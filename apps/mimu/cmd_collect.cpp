// mimu collect: subscribe to many hubs' orientation streams on an MQTT
// broker, merge them by time and record (docs/mqtt.md). With --bench-hubs it
// also starts a local mosquitto and that many simulated publishers paced in
// real time, and reports whether the collector kept up.
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <memory>
#include <mutex>
#include <random>
#include <thread>

#include "commands.hpp"
#include "mimu/math/percentile.hpp"
#include "mimu/math/units.hpp"
#include "mimu/net/clock_sync.hpp"
#include "mimu/net/collector.hpp"
#include "mimu/net/stream_publisher.hpp"

namespace mimu::cli {
namespace {

using Clock = std::chrono::steady_clock;

std::atomic<bool> g_interrupted{false};
extern "C" void on_signal(int) {
  g_interrupted = true;
}

struct CollectArgs {
  std::string broker;
  std::string mqtt_user, mqtt_password_file, mqtt_ca, mqtt_cert, mqtt_key;
  std::vector<std::string> hubs;
  std::string output;
  double duration_s = 0;
  int max_wait_ms = 200;
  int bench_hubs = 0, bench_nodes = 7;
  double bench_rate = 1000;
  bool json = false;
  bool bench_sync = false;
};

// Per simulated hub: its clock, and for followers the sync to hub00 and the
// sync errors of the frames it stamped (stamp - master's true reading).
struct BenchHub {
  std::string id;
  net::SimulatedClock clock{0, 0};
  std::unique_ptr<net::SyncFollower> follower;
  std::vector<double> sync_error_us;
};

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// One simulated hub: frames at `rate`. Without clock sync every hub stamps
// with the process clock, so the merged stream's lag is release time minus
// frame time. With it, hub00 is the master and stamps with its own drifting
// clock, the others with their estimate of it.
void publish_paced(const net::BrokerAddress& broker, BenchHub& hub, const BenchHub* master,
                   int nodes, double rate, double duration_s,
                   std::atomic<std::uint64_t>& published) {
  net::PublisherOptions po;
  po.hub_id = hub.id;
  po.broker = broker;
  for (int i = 0; i < nodes; ++i) po.node_names.push_back(fmt::format("node{}", i));
  net::StreamPublisher pub(po);
  const auto start = Clock::now();
  const auto period = std::chrono::duration<double>(1.0 / rate);
  const auto total = static_cast<std::uint64_t>(duration_s * rate);
  net::StreamFrame f;
  f.nodes.resize(static_cast<std::size_t>(nodes));
  for (std::uint64_t k = 0; k < total; ++k) {
    const auto due =
        start + std::chrono::duration_cast<Clock::duration>(period * static_cast<double>(k));
    if (k % po.frames_per_message == 0) std::this_thread::sleep_until(due);
    const std::int64_t real =
        std::chrono::duration_cast<std::chrono::nanoseconds>(due.time_since_epoch()).count();
    f.tick = k;
    if (!master) {
      f.time_ns = real;
    } else if (!hub.follower) {
      f.time_ns = hub.clock.at(real);  // the master's own clock
    } else {
      f.time_ns = hub.follower->to_master(hub.clock.at(real));
      hub.sync_error_us.push_back(static_cast<double>(f.time_ns - master->clock.at(real)) * 1e-3);
    }
    for (std::size_t i = 0; i < f.nodes.size(); ++i) {
      f.nodes[i].counter = static_cast<std::uint16_t>(k);
      f.nodes[i].device_time_ns = hub.clock.at(real);
    }
    pub.publish(f, static_cast<float>(rate));
    published.fetch_add(1, std::memory_order_relaxed);
  }
  pub.wait_acknowledged(std::chrono::seconds(10));
}

void print_status(const net::CollectorStatus& st, double elapsed_s) {
  std::uint64_t frames = 0, lost = 0, refused = 0;
  for (const auto& h : st.hubs) {
    frames += h.frames;
    lost += h.lost;
    refused += h.refused;
  }
  fmt::print(stderr,
             "collect: {:6.1f} s  hubs {}  frames {}  lost {}  rows {}  bad messages {}  "
             "implausible batches refused {}\n",
             elapsed_s, st.hubs.size(), frames, lost, st.rows_written, st.bad_messages, refused);
}

void run_collect(const CollectArgs& a) {
  std::unique_ptr<net::LocalBroker> local;
  net::BrokerAddress broker;
  if (!a.broker.empty()) {
    broker = net::BrokerAddress::parse(a.broker);
    net::add_credentials(broker, a.mqtt_user, a.mqtt_password_file, a.mqtt_ca, a.mqtt_cert,
                         a.mqtt_key);
  } else if (a.bench_hubs > 0) {
    local = std::make_unique<net::LocalBroker>();
    broker = local->address();
  }
  // Simulated hubs: with --bench-sync each gets a clock seconds off and up to
  // 100 ppm fast or slow (seeded), and all but hub00 synchronise to hub00.
  std::vector<BenchHub> hubs(static_cast<std::size_t>(a.bench_hubs));
  std::mt19937_64 rng(20261213);
  std::uniform_real_distribution<double> offset(-5.0, 5.0), drift(-100.0, 100.0);
  for (std::size_t h = 0; h < hubs.size(); ++h) {
    hubs[h].id = fmt::format("hub{:02d}", h);
    if (a.bench_sync) hubs[h].clock = net::SimulatedClock(offset(rng), drift(rng));
  }
  std::mutex lag_mutex;
  std::vector<double> lags_ms;
  net::CollectorOptions co;
  co.broker = broker;
  co.hubs = a.hubs;
  if (co.hubs.empty())
    for (const auto& h : hubs) co.hubs.push_back(h.id);  // the bench knows its hubs
  co.output_csv = a.output;
  co.max_wait = std::chrono::milliseconds(a.max_wait_ms);
  if (a.bench_hubs > 0)
    co.on_release = [&](const std::vector<net::MergedFrame>& frames) {
      // Frame times are the master's clock with --bench-sync, else the process's.
      const double now = static_cast<double>(a.bench_sync ? hubs.front().clock.now() : now_ns());
      std::lock_guard lock(lag_mutex);
      for (const auto& m : frames)
        lags_ms.push_back((now - static_cast<double>(m.frame.time_ns)) * 1e-6);
    };

  std::unique_ptr<net::SyncMaster> sync_master;
  if (a.bench_sync && !hubs.empty()) {
    sync_master = std::make_unique<net::SyncMaster>(broker, hubs[0].id, hubs[0].clock.fn());
    for (std::size_t h = 1; h < hubs.size(); ++h)
      hubs[h].follower =
          std::make_unique<net::SyncFollower>(broker, hubs[h].id, hubs[0].id, hubs[h].clock.fn());
  }
  for (auto& h : hubs)
    if (h.follower && !h.follower->wait_ready(std::chrono::seconds(10)))
      throw std::runtime_error(fmt::format("collect bench: {} did not synchronise", h.id));
  // Made once the hubs are synchronised, so that it expects all of them at once.
  net::Collector collector(co);
  fmt::print(stderr, "collect: subscribed on {} ({})\n", broker.to_string(),
             a.hubs.empty() ? "all hubs" : fmt::format("{}", fmt::join(a.hubs, ", ")));
  std::atomic<std::uint64_t> published{0};
  std::vector<std::thread> pubs;
  for (auto& h : hubs)
    pubs.emplace_back(publish_paced, broker, std::ref(h), a.bench_sync ? &hubs[0] : nullptr,
                      a.bench_nodes, a.bench_rate, a.duration_s, std::ref(published));

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const auto start = Clock::now();
  auto next_print = start + std::chrono::seconds(1);
  const double limit = a.bench_hubs > 0 ? a.duration_s + 2.0 : a.duration_s;
  while (!g_interrupted) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    if (limit > 0 && elapsed >= limit) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (Clock::now() >= next_print) {
      print_status(collector.status(), elapsed);
      next_print += std::chrono::seconds(1);
    }
  }
  for (auto& t : pubs) t.join();
  collector.stop();
  const auto st = collector.status();
  print_status(st, std::chrono::duration<double>(Clock::now() - start).count());
  if (a.bench_hubs == 0) return;

  std::uint64_t received = 0, lost = 0;
  for (const auto& h : st.hubs) {
    received += h.frames;
    lost += h.lost;
  }
  const std::uint64_t sent = published.load();
  nlohmann::ordered_json j = {{"hubs", a.bench_hubs},
                              {"nodes_per_hub", a.bench_nodes},
                              {"rate_hz", a.bench_rate},
                              {"duration_s", a.duration_s},
                              {"node_samples_per_s", a.bench_hubs * a.bench_nodes * a.bench_rate},
                              {"frames_published", sent},
                              {"frames_received", received},
                              {"frames_lost", lost + (sent - std::min(sent, received))},
                              {"released_late", st.released_late},
                              {"merged_lag_p50_ms", math::percentile(lags_ms, 0.5)},
                              {"merged_lag_p99_ms", math::percentile(lags_ms, 0.99)},
                              {"rows_written", st.rows_written}};
  std::vector<double> sync_abs;
  for (const auto& h : hubs)
    for (double e : h.sync_error_us) sync_abs.push_back(std::abs(e));
  if (a.bench_sync) {
    j["sync_error_p50_us"] = math::percentile(sync_abs, 0.5);
    j["sync_error_p99_us"] = math::percentile(sync_abs, 0.99);
    j["sync_error_max_us"] =
        sync_abs.empty() ? 0.0 : *std::max_element(sync_abs.begin(), sync_abs.end());
  }
  if (a.json) {
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print(
        "collect bench: {} hubs x {} nodes x {:g} Hz for {:g} s ({:.0f} node samples/s)\n"
        "  frames published {}, received {}, lost {}, released out of order {}\n"
        "  merged stream lag (release - frame time): p50 {:.2f} ms, p99 {:.2f} ms\n",
        a.bench_hubs, a.bench_nodes, a.bench_rate, a.duration_s,
        a.bench_hubs * a.bench_nodes * a.bench_rate, sent, received,
        j["frames_lost"].get<std::uint64_t>(), st.released_late, math::percentile(lags_ms, 0.5),
        math::percentile(lags_ms, 0.99));
    if (a.bench_sync)
      fmt::print(
          "  clock sync to hub00 (clocks +-5 s, +-100 ppm): frame time error p50 {:.1f} us, "
          "p99 {:.1f} us, max {:.1f} us\n",
          j["sync_error_p50_us"].get<double>(), j["sync_error_p99_us"].get<double>(),
          j["sync_error_max_us"].get<double>());
  }
  if (j["frames_lost"].get<std::uint64_t>() != 0 || received != sent)
    throw std::runtime_error("collect bench: the collector did not receive every frame");
}

}  // namespace

void add_collect_command(CLI::App& app) {
  auto args = std::make_shared<CollectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "collect", "Merge many hubs' orientation streams from an MQTT broker by time, and record");
  cmd->add_option("--broker", args->broker, "broker HOST:PORT (default 127.0.0.1:1883)");
  cmd->add_option("--mqtt-user", args->mqtt_user, "Log in to the broker as this user");
  cmd->add_option("--mqtt-password-file", args->mqtt_password_file,
                  "The broker password: the first line of this file");
  cmd->add_option("--mqtt-ca", args->mqtt_ca, "TLS to the broker: its CA certificate (PEM)");
  cmd->add_option("--mqtt-cert", args->mqtt_cert, "TLS client certificate (PEM)");
  cmd->add_option("--mqtt-key", args->mqtt_key, "TLS client key (PEM)");
  cmd->add_option("--hub", args->hubs, "hub id to subscribe to (repeatable; default: all)");
  cmd->add_option("-o,--output", args->output, "CSV of the merged stream (docs/mqtt.md)");
  cmd->add_option("--duration", args->duration_s, "stop after this many seconds (0: until Ctrl-C)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-wait-ms", args->max_wait_ms,
                  "how long the merge waits for a late hub before releasing without it")
      ->check(CLI::Range(1, 60000));
  cmd->add_option("--bench-hubs", args->bench_hubs,
                  "benchmark: start a local mosquitto (unless --broker) and this many simulated "
                  "hubs publishing in real time")
      ->check(CLI::Range(0, 1000));
  cmd->add_option("--bench-nodes", args->bench_nodes, "benchmark: nodes per hub")
      ->check(CLI::Range(1, 255));
  cmd->add_option("--bench-rate", args->bench_rate, "benchmark: node rate, Hz")
      ->check(CLI::Range(1.0, 10000.0));
  cmd->add_flag("--bench-sync", args->bench_sync,
                "benchmark: give each hub a drifting clock and synchronise all to hub00");
  cmd->add_flag("--json", args->json, "benchmark result as JSON");
  cmd->callback([args] {
    CollectArgs a = *args;
    if (a.bench_hubs > 0 && a.duration_s <= 0) a.duration_s = 10;
    if (a.broker.empty() && a.bench_hubs == 0) a.broker = "127.0.0.1:1883";
    run_collect(a);
  });
}

}  // namespace mimu::cli
