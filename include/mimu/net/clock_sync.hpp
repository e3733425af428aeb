// Synchronising a hub's clock to a master hub's ("two hubs run
// synchronised: one is the time master; the other's clock offset and drift
// are estimated continuously"). The follower sends timed requests over the
// broker, the master stamps them with its clock, the follower notes the
// return time: an NTP-style exchange. Offset = t2 - (t1 + t3) / 2 assumes
// equal delays both ways, which holds best for the fastest round trips, so
// the estimate fits a line (offset and drift) through the quarter of recent
// exchanges with the shortest round trip.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "mimu/net/mqtt_client.hpp"

namespace mimu::net {

/// One exchange: t1 and t3 on the follower's clock, t2 on the master's.
struct SyncSample {
  std::int64_t t1_local_ns = 0, t2_master_ns = 0, t3_local_ns = 0;
  std::int64_t round_trip_ns() const { return t3_local_ns - t1_local_ns; }
};

/// Maps the follower's clock to the master's from recent exchanges.
class ClockSync {
 public:
  explicit ClockSync(std::size_t window = 128) : window_(window) {}
  void add(const SyncSample& s);
  bool ready() const { return samples_.size() >= 4; }
  std::int64_t to_master(std::int64_t local_ns) const;
  double offset_ns() const { return a_; }        // master - local at the reference time
  double drift_ppm() const { return b_ * 1e6; }  // master runs this much faster
  std::int64_t best_round_trip_ns() const { return best_rtt_; }
  std::size_t count() const { return samples_.size(); }

 private:
  void fit();
  std::size_t window_;
  std::deque<SyncSample> samples_;
  double ref_ns_ = 0, a_ = 0, b_ = 0;
  std::int64_t best_rtt_ = 0;
};

/// A clock: nanoseconds, monotonic. The real one, or a simulated hub clock
/// with an offset and a drift against the real one (benchmarks and tests).
using ClockFn = std::function<std::int64_t()>;
std::int64_t real_now_ns();
ClockFn steady_clock_ns();

/// A hub clock running `drift_ppm` fast and `offset_s` ahead of the real
/// (steady) clock, from the moment it is made.
struct SimulatedClock {
  SimulatedClock(double offset_s, double drift_ppm);
  std::int64_t at(std::int64_t real_ns) const;  // this clock's reading at a real time
  std::int64_t now() const { return at(real_now_ns()); }
  ClockFn fn() const {
    return [c = *this] { return c.now(); };
  }
  double offset_s, drift_ppm;
  std::int64_t t0_ns;
};

/// The master's side: answers every request on mimu/v1/<master>/sync/request.
class SyncMaster {
 public:
  SyncMaster(const BrokerAddress& broker, std::string master_id, ClockFn clock);

 private:
  ClockFn clock_;
  std::unique_ptr<MqttClient> client_;
};

/// The follower's side: sends a request every `period` and keeps a ClockSync.
class SyncFollower {
 public:
  SyncFollower(const BrokerAddress& broker, std::string follower_id, std::string master_id,
               ClockFn clock, std::chrono::milliseconds period = std::chrono::milliseconds(50));
  ~SyncFollower();
  /// Master time now, on this follower's estimate; false until ready.
  bool master_now(std::int64_t& master_ns) const;
  std::int64_t to_master(std::int64_t local_ns) const;
  ClockSync estimate() const;
  bool wait_ready(std::chrono::milliseconds timeout) const;

 private:
  std::string id_, master_;
  ClockFn clock_;
  mutable std::mutex mutex_;
  ClockSync sync_;
  std::atomic<bool> stop_{false};
  std::unique_ptr<MqttClient> client_;
  std::thread thread_;
};

}  // namespace mimu::net
