#pragma once
namespace mimu::bench {
/// Registers the per-update benchmarks of every filter (idempotent).
void register_filter_benchmarks();
}  // namespace mimu::bench
