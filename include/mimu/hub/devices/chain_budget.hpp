// The bandwidth budget of the SPI daisy chain (paper section 2.3): can N
// nodes at R Hz, each sending one frame of F bytes per sample, be read over a
// 4 Mbit/s chain, and how many bridge stations (each with a chain of its own)
// does a larger suit need?
//
// One tick is one chip-select transaction: the hub asserts CS (setup time),
// clocks out a short sync/command header, waits for the nodes to latch their
// frames (turnaround), then shifts every node's frame through the chain; each
// node needs a small gap between frames to re-arm its DMA. The bits on the
// wire are only part of the tick: CS, turnaround and gaps are dead time at
// 4 MHz. A tick must fit in its period with headroom for retries and clock
// jitter (max_utilisation).
#pragma once

#include <cstddef>
#include <string>

#include "mimu/proto/daisy_chain.hpp"

namespace mimu::hub {

struct ChainLink {
  double spi_clock_hz = 4e6;  // the paper's chain
  std::size_t frame_bytes = proto::kRawFrameSize;
  std::size_t command_bytes = 2;        // sync command that starts the tick
  double cs_setup_s = 1e-6;             // CS asserted to first clock
  double cs_hold_s = 1e-6;              // last clock to CS released, and CS high time
  double turnaround_s = 5e-6;           // nodes latch the sample into their shift buffers
  double inter_frame_gap_s = 1e-6;      // per node: DMA re-arm between frames
  std::size_t max_nodes_per_chain = 7;  // electrical fan-out and latency of one chain
  double max_utilisation = 0.8;         // of the tick period; the rest is headroom
};

struct ChainBudget {
  std::size_t nodes = 0;
  double rate_hz = 0.0;
  std::size_t chains = 0;           // 1 + bridge stations
  std::size_t bridges = 0;          // extra chains behind bridge stations
  std::size_t nodes_per_chain = 0;  // the busiest chain
  double payload_bit_rate = 0.0;    // nodes x rate x frame bits, all chains
  double tick_time_s = 0.0;         // one transaction on the busiest chain
  double utilisation = 0.0;         // tick_time x rate on the busiest chain
  double overhead_fraction = 0.0;   // of the busiest chain's tick, not frame bits
  bool fits = false;                // utilisation <= max_utilisation
  std::string summary() const;
};

/// The time one chain transaction of `nodes` frames takes.
double chain_tick_time_s(const ChainLink& link, std::size_t nodes);

/// The budget for `nodes` at `rate_hz`: nodes are split evenly over as few
/// chains as max_nodes_per_chain allows (bridges = chains - 1). Throws
/// std::invalid_argument for zero nodes, a non-positive rate or a bad link.
ChainBudget chain_budget(const ChainLink& link, std::size_t nodes, double rate_hz);

/// The most nodes one chain could carry at `rate_hz` on bandwidth alone
/// (ignoring max_nodes_per_chain); 0 when not even one fits.
std::size_t max_nodes_by_bandwidth(const ChainLink& link, double rate_hz);

/// The highest rate at which `nodes` fit one chain (ignoring max_nodes_per_chain).
double max_rate_hz(const ChainLink& link, std::size_t nodes);

}  // namespace mimu::hub
