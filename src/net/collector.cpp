#include "mimu/net/collector.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cstring>

#include "mimu/net/stream_publisher.hpp"

namespace mimu::net {
namespace {

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// "mimu/v1/<hub>/<kind>" -> hub and kind; false for other topics.
bool split_topic(const std::string& topic, std::string& hub, std::string& kind) {
  const std::string prefix = "mimu/v1/";
  if (topic.rfind(prefix, 0) != 0) return false;
  const auto slash = topic.find('/', prefix.size());
  if (slash == std::string::npos) return false;
  hub = topic.substr(prefix.size(), slash - prefix.size());
  kind = topic.substr(slash + 1);
  return !hub.empty();
}

}  // namespace

Collector::Collector(CollectorOptions options) : opt_(std::move(options)), merger_(opt_.max_wait) {
  for (const auto& h : opt_.hubs) {
    check_hub_id(h);
    merger_.expect(h, now_ns());
  }
  if (!opt_.output_csv.empty()) {
    out_ = std::fopen(opt_.output_csv.c_str(), "w");
    if (!out_)
      throw MqttError(
          fmt::format("{}: cannot open for writing ({})", opt_.output_csv, std::strerror(errno)));
    std::fputs("time_ns,hub,tick,node,counter,status,flags,device_time_ns,qw,qx,qy,qz\n", out_);
  }
  thread_ = std::thread([this] { run(); });
  try {
    client_ = std::make_unique<MqttClient>(fmt::format("mimu-collect-{}", now_ns()), opt_.broker);
    auto handler = [this](const std::string& t, std::span<const std::uint8_t> p) {
      on_message(t, p);
    };
    if (opt_.hubs.empty()) {
      client_->subscribe("mimu/v1/+/orientation", 1, handler);
      client_->subscribe("mimu/v1/+/info", 1, handler);
    } else {
      for (const auto& h : opt_.hubs) {
        client_->subscribe(orientation_topic(h), 1, handler);
        client_->subscribe(info_topic(h), 1, handler);
      }
    }
  } catch (...) {
    stop_ = true;
    thread_.join();
    if (out_) std::fclose(out_);
    throw;
  }
}

Collector::~Collector() {
  stop();
}

void Collector::on_message(const std::string& topic, std::span<const std::uint8_t> payload) {
  std::string hub, kind;
  if (!split_topic(topic, hub, kind)) return;
  std::lock_guard lock(mutex_);
  if (kind == "info") {
    try {
      status_.infos[hub] = nlohmann::json::parse(payload.begin(), payload.end());
    } catch (const nlohmann::json::exception& e) {
      ++status_.bad_messages;
      status_.last_error = fmt::format("{}: info is not JSON ({})", topic, e.what());
    }
    return;
  }
  try {
    merger_.push(hub, decode_batch(payload), now_ns());
  } catch (const PayloadError& e) {
    ++status_.bad_messages;
    status_.last_error = fmt::format("{}: {}", topic, e.what());
  }
}

void Collector::run() {
  std::vector<MergedFrame> ready;
  while (!stop_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    ready.clear();
    {
      std::lock_guard lock(mutex_);
      merger_.drain(now_ns(), ready);
    }
    write(ready);
  }
}

void Collector::write(const std::vector<MergedFrame>& frames) {
  if (frames.empty()) return;
  if (opt_.on_release) opt_.on_release(frames);
  std::uint64_t rows = 0;
  if (out_) {
    fmt::memory_buffer buf;
    for (const MergedFrame& m : frames)
      for (std::size_t i = 0; i < m.frame.nodes.size(); ++i) {
        const StreamNode& s = m.frame.nodes[i];
        fmt::format_to(std::back_inserter(buf), "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                       m.frame.time_ns, m.hub, m.frame.tick, i, s.counter, s.status, s.flags,
                       s.device_time_ns, s.quat[0], s.quat[1], s.quat[2], s.quat[3]);
        ++rows;
      }
    std::fwrite(buf.data(), 1, buf.size(), out_);
  }
  std::lock_guard lock(mutex_);
  status_.rows_written += rows;
  status_.frames_released += frames.size();
}

void Collector::stop() {
  if (!client_ && !thread_.joinable()) return;
  client_.reset();  // no more callbacks
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  std::vector<MergedFrame> rest;
  {
    std::lock_guard lock(mutex_);
    merger_.drain_all(rest);
  }
  write(rest);
  if (out_) {
    std::fclose(out_);
    out_ = nullptr;
  }
}

CollectorStatus Collector::status() const {
  std::lock_guard lock(mutex_);
  CollectorStatus s = status_;
  s.hubs = merger_.stats();
  s.released_late = merger_.released_late();
  return s;
}

}  // namespace mimu::net
