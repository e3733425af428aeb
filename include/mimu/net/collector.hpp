// `mimu collect`: subscribes to the orientation streams of many hubs on an
// MQTT broker, merges them by time (time_merger.hpp) and records the merged
// stream as CSV, one row per node sample:
//   time_ns,hub,tick,node,counter,status,flags,device_time_ns,qw,qx,qy,qz
// Messages that do not decode are counted and reported, never fatal.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "mimu/net/mqtt_client.hpp"
#include "mimu/net/time_merger.hpp"

namespace mimu::net {

struct CollectorOptions {
  BrokerAddress broker;
  std::vector<std::string> hubs;  // empty: every hub publishing under mimu/v1/
  std::chrono::milliseconds max_wait{200};
  std::string output_csv;  // empty: merge and count only
  /// Called on the collector's thread with every released run of frames (in
  /// time order), e.g. to measure the merged stream's lag.
  std::function<void(const std::vector<MergedFrame>&)> on_release;
};

struct CollectorStatus {
  std::vector<HubStats> hubs;
  std::map<std::string, nlohmann::json> infos;  // each hub's retained info message
  std::uint64_t rows_written = 0;
  std::uint64_t frames_released = 0;
  std::uint64_t released_late = 0;
  std::uint64_t bad_messages = 0;
  std::string last_error;  // the last undecodable message's reason
};

class Collector {
 public:
  explicit Collector(CollectorOptions options);
  ~Collector();
  Collector(const Collector&) = delete;
  Collector& operator=(const Collector&) = delete;
  /// Releases everything still held, writes it and closes the output.
  void stop();
  CollectorStatus status() const;

 private:
  void on_message(const std::string& topic, std::span<const std::uint8_t> payload);
  void run();
  void write(const std::vector<MergedFrame>& frames);

  CollectorOptions opt_;
  std::FILE* out_ = nullptr;
  mutable std::mutex mutex_;
  TimeMerger merger_;
  CollectorStatus status_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::unique_ptr<MqttClient> client_;  // last: its callbacks use the members above
};

}  // namespace mimu::net
