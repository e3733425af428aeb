#pragma once
namespace mimu::bench {
/// Registers the simulator benchmarks (idempotent): a 7-node x 1 kHz x 60 s
/// walking session, the budget (< 10 s).
void register_sim_benchmarks();
}  // namespace mimu::bench
