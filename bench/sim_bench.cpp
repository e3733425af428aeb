// Cost of a simulated session (Google Benchmark): 7 nodes x 1 kHz x 60 s of
// walking, every node simulated (motion at 10 kHz, sensor errors, field), no
// file written. Run through `mimu bench --sim`.
#include <benchmark/benchmark.h>

#include "mimu/sim/scenario.hpp"
#include "sim_bench_registry.hpp"

namespace mimu::bench {
namespace {

void bm_walking_session(benchmark::State& state) {
  sim::ScenarioConfig c = sim::default_config("walking");
  c.duration_s = 60.0;
  c.rate_hz = 1000.0;
  const sim::Scenario sc = sim::build_scenario(c);
  const sim::SimOptions opt = sim::sim_options(c);
  for (auto _ : state) {
    std::size_t samples = 0;
    for (std::size_t i = 0; i < sc.nodes.size(); ++i)
      samples += sim::simulate_node(sc, i, opt).gyr.size();
    benchmark::DoNotOptimize(samples);
  }
}

}  // namespace

void register_sim_benchmarks() {
  static bool done = false;
  if (done) return;
  done = true;
  benchmark::RegisterBenchmark("sim/walking_7x1kHz_60s", bm_walking_session)
      ->Unit(benchmark::kSecond)
      ->Iterations(1);
}

}  // namespace mimu::bench
