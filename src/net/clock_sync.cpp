#include "mimu/net/clock_sync.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "mimu/net/stream_publisher.hpp"

namespace mimu::net {
namespace {

std::string request_topic(const std::string& master) {
  return "mimu/v1/" + master + "/sync/request";
}
std::string reply_topic(const std::string& follower) {
  return "mimu/v1/" + follower + "/sync/reply";
}

// Request: follower id length u8, id, t1 i64. Reply: t1 i64, t2 i64.
std::vector<std::uint8_t> pack(const std::string& id, std::int64_t a, std::int64_t b, bool reply) {
  std::vector<std::uint8_t> out;
  if (!reply) {
    out.push_back(static_cast<std::uint8_t>(id.size()));
    out.insert(out.end(), id.begin(), id.end());
  }
  const auto at = out.size();
  out.resize(at + (reply ? 16 : 8));
  std::memcpy(out.data() + at, &a, 8);
  if (reply) std::memcpy(out.data() + at + 8, &b, 8);
  return out;
}

}  // namespace

void ClockSync::add(const SyncSample& s) {
  if (s.round_trip_ns() < 0) return;  // not a real exchange
  samples_.push_back(s);
  while (samples_.size() > window_) samples_.pop_front();
  fit();
}

void ClockSync::fit() {
  // The fastest quarter of the exchanges (at least 4) carry the least
  // asymmetric delay; fit offset = a + b (t - ref) through them.
  std::vector<const SyncSample*> v;
  for (const auto& s : samples_) v.push_back(&s);
  std::sort(v.begin(), v.end(), [](const SyncSample* x, const SyncSample* y) {
    return x->round_trip_ns() < y->round_trip_ns();
  });
  best_rtt_ = v.front()->round_trip_ns();
  const std::size_t keep = std::min(v.size(), std::max<std::size_t>(4, v.size() / 4));
  v.resize(keep);
  ref_ns_ = 0.5 * (static_cast<double>(samples_.back().t1_local_ns) +
                   static_cast<double>(samples_.back().t3_local_ns));
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const SyncSample* s : v) {
    const double mid =
        0.5 * (static_cast<double>(s->t1_local_ns) + static_cast<double>(s->t3_local_ns));
    const double x = mid - ref_ns_;
    const double y = static_cast<double>(s->t2_master_ns) - mid;
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  const double n = static_cast<double>(v.size());
  const double den = n * sxx - sx * sx;
  // A drift needs exchanges spread over time; with them bunched, offset only.
  b_ = den > 1e-6 * n * n * 1e12 ? (n * sxy - sx * sy) / den : 0.0;
  a_ = (sy - b_ * sx) / n;
}

std::int64_t ClockSync::to_master(std::int64_t local_ns) const {
  const double x = static_cast<double>(local_ns) - ref_ns_;
  return local_ns + static_cast<std::int64_t>(a_ + b_ * x);
}

std::int64_t real_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

ClockFn steady_clock_ns() {
  return &real_now_ns;
}

SimulatedClock::SimulatedClock(double offset, double drift)
    : offset_s(offset), drift_ppm(drift), t0_ns(real_now_ns()) {}

std::int64_t SimulatedClock::at(std::int64_t real_ns) const {
  return real_ns + static_cast<std::int64_t>(
                       offset_s * 1e9 + drift_ppm * 1e-6 * static_cast<double>(real_ns - t0_ns));
}

SyncMaster::SyncMaster(const BrokerAddress& broker, std::string master_id, ClockFn clock)
    : clock_(std::move(clock)) {
  check_hub_id(master_id);
  client_ = std::make_unique<MqttClient>("mimu-sync-master-" + master_id, broker);
  MqttClient* c = client_.get();
  client_->subscribe(request_topic(master_id), 0,
                     [this, c](const std::string&, std::span<const std::uint8_t> p) {
                       const std::int64_t t2 = clock_();
                       if (p.empty() || p.size() != 1u + p[0] + 8u) return;  // not a request
                       const std::string id(reinterpret_cast<const char*>(p.data() + 1), p[0]);
                       std::int64_t t1;
                       std::memcpy(&t1, p.data() + 1 + p[0], 8);
                       // The id becomes a topic level: anything but one plain
                       // level (a wildcard '#', '+', a '/') is not a request.
                       try {
                         check_hub_id(id);
                       } catch (const MqttError&) {
                         return;
                       }
                       try {
                         c->publish(reply_topic(id), pack(id, t1, t2, true), 0);
                       } catch (const MqttError&) {
                         // The broker is away: the follower asks again.
                       }
                     });
}

SyncFollower::SyncFollower(const BrokerAddress& broker, std::string follower_id,
                           std::string master_id, ClockFn clock, std::chrono::milliseconds period)
    : id_(std::move(follower_id)), master_(std::move(master_id)), clock_(std::move(clock)) {
  check_hub_id(id_);
  check_hub_id(master_);
  client_ = std::make_unique<MqttClient>("mimu-sync-" + id_, broker);
  client_->subscribe(reply_topic(id_), 0,
                     [this](const std::string&, std::span<const std::uint8_t> p) {
                       const std::int64_t t3 = clock_();
                       if (p.size() != 16) return;
                       SyncSample s;
                       std::memcpy(&s.t1_local_ns, p.data(), 8);
                       std::memcpy(&s.t2_master_ns, p.data() + 8, 8);
                       s.t3_local_ns = t3;
                       std::lock_guard lock(mutex_);
                       sync_.add(s);
                     });
  thread_ = std::thread([this, period] {
    while (!stop_) {
      try {
        client_->publish(request_topic(master_), pack(id_, clock_(), 0, false), 0);
      } catch (const MqttError&) {
        // The broker is away: the estimate holds; requests resume when it returns.
      }
      std::this_thread::sleep_for(period);
    }
  });
}

SyncFollower::~SyncFollower() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  client_.reset();
}

bool SyncFollower::master_now(std::int64_t& master_ns) const {
  std::lock_guard lock(mutex_);
  if (!sync_.ready()) return false;
  master_ns = sync_.to_master(clock_());
  return true;
}

std::int64_t SyncFollower::to_master(std::int64_t local_ns) const {
  std::lock_guard lock(mutex_);
  return sync_.to_master(local_ns);
}

ClockSync SyncFollower::estimate() const {
  std::lock_guard lock(mutex_);
  return sync_;
}

bool SyncFollower::wait_ready(std::chrono::milliseconds timeout) const {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    {
      std::lock_guard lock(mutex_);
      if (sync_.count() >= 16) return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

}  // namespace mimu::net
