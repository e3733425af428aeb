// Hub benchmarks, run by `mimu hub bench`: latency from a
// sample's hub time to its receipt by TCP clients on loopback, and the
// largest node count one core sustains at 1 kHz with fusion and one client.
// Real hubs (in-process, port 0) and real clients; not Google Benchmark,
// because what is measured is a distribution over a running system.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mimu::bench {

struct HubLatencyOptions {
  int nodes = 7;
  double rate_hz = 1000;
  int clients = 4;
  double seconds = 3;
  int runs = 5;
  std::string filter = "robust";
  int realtime_priority = 0;  // SCHED_FIFO for acquisition, I/O and client threads (0: normal)
};

struct HubLatencyRun {
  double p50_us = 0, p99_us = 0, max_us = 0;
  std::uint64_t messages = 0, dropped = 0, gaps = 0;
};

/// One run: a hub, `clients` clients subscribed to every node's orientation.
HubLatencyRun hub_latency_run(const HubLatencyOptions& o);

struct HubCapacityOptions {
  double rate_hz = 1000;
  double seconds = 3;
  int cpu = 0;  // pinned to this core (-1: not pinned)
  int lo = 7, hi = 8192;
  std::string filter = "robust";
  int realtime_priority = 0;
};

struct HubCapacityProbe {
  int nodes = 0;
  bool sustained = false;
  std::uint64_t ticks = 0, expected = 0, received = 0, dropped = 0, gaps = 0, late_ticks = 0;
  double mean_tick_work_us = 0;
};

/// One probe: does the hub run `nodes` nodes for `seconds` with no frame lost?
HubCapacityProbe hub_capacity_probe(int nodes, const HubCapacityOptions& o);

/// Prints the latency medians over runs, then the binary-searched capacity.
/// Returns 0, or 1 when the latency goal (p99 <= 1 ms) was missed.
int run_hub_bench(const HubLatencyOptions& lat, const HubCapacityOptions& cap, bool latency,
                  bool capacity);

}  // namespace mimu::bench
