// Replay of recordings as a node chain: any file `mimu eval`
// reads (BROAD-layout HDF5 or CSV); one file per node. The recording's
// timestamps are the nodes' device times; the hub paces the ticks, at real
// speed or faster (HubOptions::speed). Lower rates are integer decimations
// of the recording's rate.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/io/recording.hpp"

namespace mimu::hub {

struct ReplayOptions {
  std::vector<std::string> files;
  bool loop = false;  // start again at the end instead of ending
};

class ReplaySource : public NodeSource {
 public:
  /// Reads the files; throws io::IoError naming a bad file, std::invalid_argument
  /// when there is none or their rates differ.
  explicit ReplaySource(const ReplayOptions& opt);

  std::vector<NodeInfo> nodes() const override { return info_; }
  bool supports_rate(double hz) const override;
  void set_rate(double hz) override;
  double rate() const override { return rate_.load(); }
  bool read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) override;

  double recording_rate() const { return base_rate_; }
  std::size_t samples() const { return length_; }

 private:
  std::vector<io::Recording> recs_;
  std::vector<NodeInfo> info_;
  std::vector<std::uint16_t> counters_;
  double base_rate_ = 0;
  std::atomic<double> rate_;
  std::size_t length_ = 0;
  std::size_t position_ = 0;
  bool loop_ = false;
  std::int64_t loop_offset_ns_ = 0;
};

}  // namespace mimu::hub
