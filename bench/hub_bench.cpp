#include "hub_bench.hpp"

#include <fmt/format.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <thread>

#include "mimu/hub/hub.hpp"
#include "mimu/hub/server/hub_client.hpp"
#include "mimu/math/percentile.hpp"
#include "mimu/math/units.hpp"

namespace mimu::bench {

namespace {

double median(std::vector<double> v) {
  return math::percentile(std::move(v), 0.5);
}

hub::HubOptions bench_hub(int nodes, double rate, const std::string& filter, int rt) {
  hub::HubOptions h;
  h.pipeline.realtime_priority = rt;
  h.server.realtime_priority = rt;
  h.sim.nodes = nodes;
  h.sim.rate_hz = rate;
  h.sim.loop_s = 6;
  h.pipeline.filter = filter;
  h.server.port = 0;
  h.server.client_queue_frames = 1024;
  return h;
}

struct ClientTally {
  std::vector<double> latency_us;
  std::uint64_t messages = 0, dropped = 0, gaps = 0;
  std::uint64_t first_tick = 0, last_tick = 0;
  bool any = false;
};

// Receives orientation messages until `stop`; one latency per message.
void receive(std::uint16_t port, int nodes, std::atomic<bool>& stop, ClientTally& t,
             std::atomic<int>& ready, int rt) {
  (void)hub::make_thread_realtime(rt);
  hub::ClientOptions co;
  co.port = port;
  hub::HubClient c(co);
  c.subscribe("orientation");
  ++ready;
  while (!stop) {
    auto m = c.next(std::chrono::milliseconds(100));
    if (!m || m->type != hub::proto::MsgType::kData) continue;
    const std::int64_t now = hub::hub_now_ns();
    const auto d = hub::proto::decode_data(m->payload);
    if (static_cast<int>(d.nodes.size()) != nodes || d.nodes.empty()) continue;
    t.latency_us.push_back(static_cast<double>(now - d.nodes[0].receive_time_ns) * 1e-3);
    if (t.any && d.tick != t.last_tick + 1) t.gaps += d.tick - t.last_tick - 1;
    if (!t.any) t.first_tick = d.tick;
    t.any = true;
    t.last_tick = d.tick;
    t.dropped = d.dropped;
    ++t.messages;
  }
}

}  // namespace

HubLatencyRun hub_latency_run(const HubLatencyOptions& o) {
  hub::Hub h(bench_hub(o.nodes, o.rate_hz, o.filter, o.realtime_priority));
  h.start();
  std::atomic<bool> stop{false};
  std::atomic<int> ready{0};
  std::vector<ClientTally> tallies(static_cast<std::size_t>(o.clients));
  std::vector<std::thread> threads;
  for (int i = 0; i < o.clients; ++i)
    threads.emplace_back(receive, h.port(), o.nodes, std::ref(stop),
                         std::ref(tallies[static_cast<std::size_t>(i)]), std::ref(ready),
                         o.realtime_priority);
  while (ready < o.clients) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(o.seconds * 1000)));
  stop = true;
  for (auto& t : threads) t.join();
  h.stop();
  HubLatencyRun r;
  std::vector<double> all;
  for (auto& t : tallies) {
    all.insert(all.end(), t.latency_us.begin(), t.latency_us.end());
    r.messages += t.messages;
    r.dropped += t.dropped;
    r.gaps += t.gaps;
  }
  r.p50_us = math::percentile(all, 0.5);
  r.p99_us = math::percentile(all, 0.99);
  r.max_us = all.empty() ? 0 : *std::max_element(all.begin(), all.end());
  return r;
}

HubCapacityProbe hub_capacity_probe(int nodes, const HubCapacityOptions& o) {
  HubCapacityProbe p;
  p.nodes = nodes;
  hub::Hub h(bench_hub(nodes, o.rate_hz, o.filter, o.realtime_priority));
  h.start();
  std::atomic<bool> stop{false};
  std::atomic<int> ready{0};
  ClientTally t;
  std::thread th(receive, h.port(), nodes, std::ref(stop), std::ref(t), std::ref(ready),
                 o.realtime_priority);
  while (ready < 1) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const auto t0 = h.pipeline().status().ticks;
  const auto start = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(o.seconds * 1000)));
  const auto st = h.pipeline().status();
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // Let the client take what is in flight, then stop.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  stop = true;
  th.join();
  h.stop();
  p.ticks = st.ticks - t0;
  p.expected = static_cast<std::uint64_t>(elapsed * o.rate_hz);
  p.received = t.messages;
  p.dropped = t.dropped;
  p.gaps = t.gaps;
  p.late_ticks = st.late_ticks;
  p.mean_tick_work_us = st.mean_tick_work_us;
  // Sustained: the pipeline kept the rate (within 1 %) and the client got
  // every frame, in order, with none dropped.
  p.sustained =
      p.ticks + p.expected / 100 >= p.expected && p.dropped == 0 && p.gaps == 0 && p.received > 0;
  return p;
}

int run_hub_bench(const HubLatencyOptions& lat, const HubCapacityOptions& cap, bool latency,
                  bool capacity) {
  int rc = 0;
  if (latency) {
    fmt::print(
        "latency: {} nodes x {:.0f} Hz, filter {}, {} clients on loopback TCP, {} runs of "
        "{:.0f} s, {}\n",
        lat.nodes, lat.rate_hz, lat.filter, lat.clients, lat.runs, lat.seconds,
        lat.realtime_priority > 0 ? fmt::format("SCHED_FIFO priority {}", lat.realtime_priority)
                                  : std::string("normal scheduling"));
    std::vector<double> p50, p99, mx;
    for (int i = 0; i < lat.runs; ++i) {
      const HubLatencyRun r = hub_latency_run(lat);
      fmt::print(
          "  run {}: p50 {:7.1f} us  p99 {:7.1f} us  max {:8.1f} us  messages {}  dropped "
          "{}  gaps {}\n",
          i + 1, r.p50_us, r.p99_us, r.max_us, r.messages, r.dropped, r.gaps);
      p50.push_back(r.p50_us);
      p99.push_back(r.p99_us);
      mx.push_back(r.max_us);
    }
    const double m99 = median(p99);
    fmt::print(
        "latency medians over runs: p50 {:.1f} us, p99 {:.1f} us (goal p99 <= 1000 us: {})\n",
        median(p50), m99, m99 <= 1000 ? "met" : "missed");
    if (m99 > 1000) rc = 1;
  }
  if (capacity) {
    if (cap.cpu >= 0) {
      cpu_set_t set;
      CPU_ZERO(&set);
      CPU_SET(cap.cpu, &set);
      if (sched_setaffinity(0, sizeof set, &set) != 0)
        fmt::print(stderr, "warning: cannot pin to cpu {}\n", cap.cpu);
    }
    fmt::print(
        "capacity: {:.0f} Hz, filter {}, one client, {} pinned to cpu {}, {:.0f} s per probe\n",
        cap.rate_hz, cap.filter, "hub and client", cap.cpu, cap.seconds);
    int lo = cap.lo, hi = cap.hi;  // lo sustained (assumed), hi not
    auto show = [](const HubCapacityProbe& p) {
      fmt::print(
          "  {:5d} nodes: {}  ticks {}/{}  received {}  dropped {}  gaps {}  late ticks {}  "
          "work {:.0f} us/tick\n",
          p.nodes, p.sustained ? "sustained" : "LOST     ", p.ticks, p.expected, p.received,
          p.dropped, p.gaps, p.late_ticks, p.mean_tick_work_us);
    };
    const HubCapacityProbe first = hub_capacity_probe(lo, cap);
    show(first);
    if (!first.sustained) {
      fmt::print("capacity: even {} nodes are not sustained\n", lo);
      return rc;
    }
    while (hi - lo > std::max(1, lo / 50)) {
      const int mid = lo + (hi - lo) / 2;
      const HubCapacityProbe p = hub_capacity_probe(mid, cap);
      show(p);
      (p.sustained ? lo : hi) = mid;
    }
    fmt::print(
        "capacity: {} nodes at {:.0f} Hz on one core with fusion and one client, no frame "
        "lost (goal >= 500: {})\n",
        lo, cap.rate_hz, lo >= 500 ? "met" : "missed");
  }
  return rc;
}

}  // namespace mimu::bench
