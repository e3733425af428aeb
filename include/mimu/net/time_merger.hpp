// Merges the frame streams of many hubs into one stream ordered by time
// (`mimu collect`). A frame is released once no live hub can still
// send an earlier one (its time is at or before every live hub's newest
// frame), or once it has waited `max_wait`: a hub that falls silent delays
// the merged stream by at most that much and never stalls it. Counts per hub
// what arrived, what was lost (gaps in the tick counter) and what came out of
// order.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "mimu/net/stream_payload.hpp"

namespace mimu::net {

struct MergedFrame {
  std::string hub;
  float rate_hz = 0;
  StreamFrame frame;
};

struct HubStats {
  std::string hub;
  std::uint64_t batches = 0;
  std::uint64_t frames = 0;
  std::uint64_t lost = 0;          // ticks skipped between consecutive frames
  std::uint64_t out_of_order = 0;  // frames whose tick is not after the previous one
  std::uint64_t refused = 0;       // batches refused as implausible (TimeMerger::push)
  std::uint64_t first_tick = 0, last_tick = 0;
  std::int64_t last_time_ns = 0;
};

class TimeMerger {
 public:
  explicit TimeMerger(std::chrono::nanoseconds max_wait) : max_wait_ns_(max_wait.count()) {}

  /// Registers a hub before its first frame: until it is heard from (or
  /// max_wait has passed since `now_ns`), nothing is released that it could
  /// still precede. Without this a hub joins the merge at its first frame.
  void expect(const std::string& hub, std::int64_t now_ns);
  void push(const std::string& hub, const StreamBatch& batch, std::int64_t arrival_ns);
  /// Appends to `out`, in time order, every frame that may be released at `now_ns`.
  void drain(std::int64_t now_ns, std::vector<MergedFrame>& out);
  /// Releases everything still held (end of a session).
  void drain_all(std::vector<MergedFrame>& out);

  std::vector<HubStats> stats() const;
  /// Frames released with a time before one released earlier (a hub that was
  /// later than max_wait); 0 when the merge is exact.
  std::uint64_t released_late() const { return released_late_; }
  std::size_t pending() const { return pending_.size(); }

 private:
  struct Pending {
    std::size_t hub;
    std::int64_t arrival_ns;
    MergedFrame frame;
  };
  struct HubState {
    HubStats stats;
    std::int64_t last_arrival_ns = 0;
    bool any = false;
    bool expected = false;
  };
  HubState& state(const std::string& hub);
  static bool plausible(const HubState& h, const StreamBatch& batch);
  void release(std::multimap<std::int64_t, Pending>::iterator it, std::vector<MergedFrame>& out);

  std::int64_t max_wait_ns_;
  std::vector<HubState> hubs_;
  std::map<std::string, std::size_t> index_;
  std::multimap<std::int64_t, Pending> pending_;  // by frame time
  std::int64_t last_released_ns_ = INT64_MIN;
  bool released_any_ = false;
  std::uint64_t released_late_ = 0;
};

}  // namespace mimu::net
