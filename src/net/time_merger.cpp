#include "mimu/net/time_merger.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mimu::net {

TimeMerger::HubState& TimeMerger::state(const std::string& hub) {
  auto [it, inserted] = index_.try_emplace(hub, hubs_.size());
  if (inserted) {
    hubs_.emplace_back();
    hubs_.back().stats.hub = hub;
  }
  return hubs_[it->second];
}

void TimeMerger::expect(const std::string& hub, std::int64_t now_ns) {
  HubState& h = state(hub);
  if (!h.any) h.last_arrival_ns = now_ns;
  h.expected = true;
}

namespace {

// Bounds a genuine hub stays within: a gap of an hour of ticks is longer
// than any broker outage a session survives, and a tick's time may run
// ahead of its tick count (a stalled hub resumes pacing from now) but not by
// more than a minute per gap, nor go back by more than a second (a
// follower's clock estimate is corrected by milliseconds).
constexpr double kMaxRateHz = 100000;
constexpr double kMaxGapS = 3600;
constexpr double kMaxAheadS = 60, kMaxBehindS = 1;

}  // namespace

bool TimeMerger::plausible(const HubState& h, const StreamBatch& batch) {
  if (!std::isfinite(batch.rate_hz) || batch.rate_hz <= 0 || batch.rate_hz > kMaxRateHz)
    return false;
  bool any = h.any;
  std::uint64_t last_tick = h.stats.last_tick;
  std::int64_t last_time = h.stats.last_time_ns;
  for (const StreamFrame& f : batch.frames) {
    if (any) {
      const double dticks = static_cast<double>(f.tick) - static_cast<double>(last_tick);
      const double dt_s = (static_cast<double>(f.time_ns) - static_cast<double>(last_time)) * 1e-9;
      const double span_s = dticks / batch.rate_hz;
      if (std::abs(span_s) > kMaxGapS) return false;
      if (dt_s > span_s + kMaxAheadS || dt_s < span_s - kMaxBehindS) return false;
    }
    if (!any || f.tick > last_tick) {
      last_tick = f.tick;
      last_time = f.time_ns;
    }
    any = true;
  }
  return true;
}

void TimeMerger::push(const std::string& hub, const StreamBatch& batch, std::int64_t arrival_ns) {
  HubState& h = state(hub);
  const std::size_t index = index_.at(hub);
  // A spoofed or corrupt batch (a time of INT64_MAX, a tick far ahead that
  // would count 10^19 lost frames) is refused whole and counted.
  if (!plausible(h, batch)) {
    ++h.stats.refused;
    return;
  }
  ++h.stats.batches;
  h.last_arrival_ns = arrival_ns;
  for (const StreamFrame& f : batch.frames) {
    if (!h.any) {
      h.stats.first_tick = f.tick;
    } else if (f.tick <= h.stats.last_tick) {
      ++h.stats.out_of_order;
    } else {
      h.stats.lost += f.tick - h.stats.last_tick - 1;
    }
    if (!h.any || f.tick > h.stats.last_tick) {
      h.stats.last_tick = f.tick;
      h.stats.last_time_ns = f.time_ns;
    }
    h.any = true;
    ++h.stats.frames;
    pending_.emplace(f.time_ns, Pending{index, arrival_ns, MergedFrame{hub, batch.rate_hz, f}});
  }
}

void TimeMerger::release(std::multimap<std::int64_t, Pending>::iterator it,
                         std::vector<MergedFrame>& out) {
  if (released_any_ && it->first < last_released_ns_) ++released_late_;
  last_released_ns_ = std::max(last_released_ns_, it->first);
  released_any_ = true;
  out.push_back(std::move(it->second.frame));
}

void TimeMerger::drain(std::int64_t now_ns, std::vector<MergedFrame>& out) {
  // The watermark: the oldest newest-frame among hubs heard from recently.
  std::int64_t watermark = std::numeric_limits<std::int64_t>::max();
  bool any_live = false;
  for (const HubState& h : hubs_) {
    if ((!h.any && !h.expected) || now_ns - h.last_arrival_ns > max_wait_ns_) continue;
    // An expected hub not heard from yet could still send anything.
    watermark = h.any ? std::min(watermark, h.stats.last_time_ns)
                      : std::numeric_limits<std::int64_t>::min();
    any_live = true;
  }
  while (!pending_.empty()) {
    auto it = pending_.begin();
    const bool safe = any_live && it->first <= watermark;
    const bool waited = now_ns - it->second.arrival_ns > max_wait_ns_;
    if (!safe && !waited) break;
    release(it, out);
    pending_.erase(it);
  }
}

void TimeMerger::drain_all(std::vector<MergedFrame>& out) {
  while (!pending_.empty()) {
    release(pending_.begin(), out);
    pending_.erase(pending_.begin());
  }
}

std::vector<HubStats> TimeMerger::stats() const {
  std::vector<HubStats> s;
  for (const HubState& h : hubs_) s.push_back(h.stats);
  return s;
}

}  // namespace mimu::net
