#include "mimu/hub/devices/chain_budget.hpp"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace mimu::hub {
namespace {

void check(const ChainLink& l) {
  if (!(l.spi_clock_hz > 0.0) || l.frame_bytes == 0 || l.max_nodes_per_chain == 0 ||
      !(l.max_utilisation > 0.0) || l.max_utilisation > 1.0 || l.cs_setup_s < 0.0 ||
      l.cs_hold_s < 0.0 || l.turnaround_s < 0.0 || l.inter_frame_gap_s < 0.0) {
    throw std::invalid_argument(
        "chain link: clock, frame size and nodes per chain must be positive, times >= 0, "
        "max_utilisation in (0, 1]");
  }
}

}  // namespace

double chain_tick_time_s(const ChainLink& l, std::size_t nodes) {
  const double bit = 1.0 / l.spi_clock_hz;
  return l.cs_setup_s + static_cast<double>(l.command_bytes * 8) * bit + l.turnaround_s +
         static_cast<double>(nodes) *
             (static_cast<double>(l.frame_bytes * 8) * bit + l.inter_frame_gap_s) +
         l.cs_hold_s;
}

ChainBudget chain_budget(const ChainLink& l, std::size_t nodes, double rate_hz) {
  check(l);
  if (nodes == 0) throw std::invalid_argument("chain budget: no nodes");
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz))
    throw std::invalid_argument(fmt::format("chain budget: rate {} Hz is not positive", rate_hz));
  ChainBudget b;
  b.nodes = nodes;
  b.rate_hz = rate_hz;
  b.chains = (nodes + l.max_nodes_per_chain - 1) / l.max_nodes_per_chain;
  b.bridges = b.chains - 1;
  b.nodes_per_chain = (nodes + b.chains - 1) / b.chains;
  b.payload_bit_rate = static_cast<double>(nodes * l.frame_bytes * 8) * rate_hz;
  b.tick_time_s = chain_tick_time_s(l, b.nodes_per_chain);
  b.utilisation = b.tick_time_s * rate_hz;
  const double frame_time =
      static_cast<double>(b.nodes_per_chain * l.frame_bytes * 8) / l.spi_clock_hz;
  b.overhead_fraction = 1.0 - frame_time / b.tick_time_s;
  b.fits = b.utilisation <= l.max_utilisation;
  return b;
}

std::size_t max_nodes_by_bandwidth(const ChainLink& l, double rate_hz) {
  check(l);
  if (!(rate_hz > 0.0)) throw std::invalid_argument("chain budget: rate must be positive");
  const double period = l.max_utilisation / rate_hz;
  const double fixed = chain_tick_time_s(l, 0);
  const double per_node = chain_tick_time_s(l, 1) - fixed;
  if (period < fixed + per_node) return 0;
  // Floor, then correct for rounding at the boundary.
  auto n = static_cast<std::size_t>((period - fixed) / per_node);
  while (n > 0 && chain_tick_time_s(l, n) * rate_hz > l.max_utilisation) --n;
  while (chain_tick_time_s(l, n + 1) * rate_hz <= l.max_utilisation) ++n;
  return n;
}

double max_rate_hz(const ChainLink& l, std::size_t nodes) {
  check(l);
  return l.max_utilisation / chain_tick_time_s(l, nodes);
}

std::string ChainBudget::summary() const {
  return fmt::format(
      "{} nodes at {:g} Hz: {} chain(s) ({} bridge(s)), {} nodes on the busiest, payload "
      "{:.3f} Mbit/s, tick {:.1f} us, utilisation {:.1f}% ({:.1f}% of it overhead), {}",
      nodes, rate_hz, chains, bridges, nodes_per_chain, payload_bit_rate * 1e-6, tick_time_s * 1e6,
      utilisation * 100.0, overhead_fraction * 100.0, fits ? "fits" : "does not fit");
}

}  // namespace mimu::hub
