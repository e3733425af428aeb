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
#include <thread>

#include "commands.hpp"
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
  std::vector<std::string> hubs;
  std::string output;
  double duration_s = 0;
  int max_wait_ms = 200;
  int bench_hubs = 0, bench_nodes = 7;
  double bench_rate = 1000;
  bool json = false;
};

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// One simulated hub: frames at `rate` stamped with the process clock, so the
// merged stream's lag is release time minus frame time.
void publish_paced(const net::BrokerAddress& broker, const std::string& id, int nodes, double rate,
                   double duration_s, std::atomic<std::uint64_t>& published) {
  net::PublisherOptions po;
  po.hub_id = id;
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
    f.tick = k;
    f.time_ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(due.time_since_epoch()).count();
    for (std::size_t i = 0; i < f.nodes.size(); ++i) {
      f.nodes[i].counter = static_cast<std::uint16_t>(k);
      f.nodes[i].device_time_ns = f.time_ns;
    }
    pub.publish(f, static_cast<float>(rate));
    published.fetch_add(1, std::memory_order_relaxed);
  }
  pub.wait_acknowledged(std::chrono::seconds(10));
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

void print_status(const net::CollectorStatus& st, double elapsed_s) {
  std::uint64_t frames = 0, lost = 0;
  for (const auto& h : st.hubs) {
    frames += h.frames;
    lost += h.lost;
  }
  fmt::print(stderr, "collect: {:6.1f} s  hubs {}  frames {}  lost {}  rows {}  bad messages {}\n",
             elapsed_s, st.hubs.size(), frames, lost, st.rows_written, st.bad_messages);
}

void run_collect(const CollectArgs& a) {
  std::unique_ptr<net::LocalBroker> local;
  net::BrokerAddress broker;
  if (!a.broker.empty()) {
    broker = net::BrokerAddress::parse(a.broker);
  } else if (a.bench_hubs > 0) {
    local = std::make_unique<net::LocalBroker>();
    broker = local->address();
  }
  std::mutex lag_mutex;
  std::vector<double> lags_ms;
  net::CollectorOptions co;
  co.broker = broker;
  co.hubs = a.hubs;
  co.output_csv = a.output;
  co.max_wait = std::chrono::milliseconds(a.max_wait_ms);
  if (a.bench_hubs > 0)
    co.on_release = [&](const std::vector<net::MergedFrame>& frames) {
      const double now = static_cast<double>(now_ns());
      std::lock_guard lock(lag_mutex);
      for (const auto& m : frames)
        lags_ms.push_back((now - static_cast<double>(m.frame.time_ns)) * 1e-6);
    };
  net::Collector collector(co);
  fmt::print(stderr, "collect: subscribed on {} ({})\n", broker.to_string(),
             a.hubs.empty() ? "all hubs" : fmt::format("{}", fmt::join(a.hubs, ", ")));

  std::atomic<std::uint64_t> published{0};
  std::vector<std::thread> pubs;
  for (int h = 0; h < a.bench_hubs; ++h)
    pubs.emplace_back(publish_paced, broker, fmt::format("hub{:02d}", h), a.bench_nodes,
                      a.bench_rate, a.duration_s, std::ref(published));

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
                              {"merged_lag_p50_ms", percentile(lags_ms, 0.5)},
                              {"merged_lag_p99_ms", percentile(lags_ms, 0.99)},
                              {"rows_written", st.rows_written}};
  if (a.json) {
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print(
        "collect bench: {} hubs x {} nodes x {:g} Hz for {:g} s ({:.0f} node samples/s)\n"
        "  frames published {}, received {}, lost {}, released out of order {}\n"
        "  merged stream lag (release - frame time): p50 {:.2f} ms, p99 {:.2f} ms\n",
        a.bench_hubs, a.bench_nodes, a.bench_rate, a.duration_s,
        a.bench_hubs * a.bench_nodes * a.bench_rate, sent, received,
        j["frames_lost"].get<std::uint64_t>(), st.released_late, percentile(lags_ms, 0.5),
        percentile(lags_ms, 0.99));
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
  cmd->add_flag("--json", args->json, "benchmark result as JSON");
  cmd->callback([args] {
    CollectArgs a = *args;
    if (a.bench_hubs > 0 && a.duration_s <= 0) a.duration_s = 10;
    if (a.broker.empty() && a.bench_hubs == 0) a.broker = "127.0.0.1:1883";
    run_collect(a);
  });
}

}  // namespace mimu::cli
