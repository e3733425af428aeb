#include "mimu/net/stream_publisher.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

#include <nlohmann/json.hpp>

namespace mimu::net {

std::string info_topic(const std::string& hub_id) {
  return "mimu/v1/" + hub_id + "/info";
}
std::string orientation_topic(const std::string& hub_id) {
  return "mimu/v1/" + hub_id + "/orientation";
}

void check_hub_id(const std::string& id) {
  const bool ok_len = !id.empty() && id.size() <= 64;
  bool ok_chars = true;
  for (char c : id)
    ok_chars = ok_chars && ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                            (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.');
  if (!ok_len || !ok_chars)
    throw MqttError(fmt::format(
        "hub id '{}' is not one topic level (1-64 of letters, digits, '-', '_', '.')", id));
}

StreamPublisher::StreamPublisher(PublisherOptions options) : opt_(std::move(options)) {
  check_hub_id(opt_.hub_id);
  if (opt_.frames_per_message == 0 || opt_.frames_per_message > kStreamMaxFrames)
    throw MqttError(
        fmt::format("frames per message {} (1 to {})", opt_.frames_per_message, kStreamMaxFrames));
  client_ = std::make_unique<MqttClient>("mimu-pub-" + opt_.hub_id, opt_.broker);
  const nlohmann::json info = {{"hub", opt_.hub_id},
                               {"layout_version", kStreamVersion},
                               {"nodes", opt_.node_names},
                               {"frames_per_message", opt_.frames_per_message}};
  const std::string text = info.dump();
  client_->publish(info_topic(opt_.hub_id),
                   {reinterpret_cast<const std::uint8_t*>(text.data()), text.size()}, 1, true);
  seen_connects_ = client_->connects();
}

void StreamPublisher::publish(const StreamFrame& frame, float rate_hz) {
  if (!batch_.frames.empty() &&
      (batch_.rate_hz != rate_hz || batch_.frames.front().nodes.size() != frame.nodes.size()))
    flush();
  batch_.rate_hz = rate_hz;
  batch_.frames.push_back(frame);
  ++frames_;
  if (batch_.frames.size() >= opt_.frames_per_message) flush();
}

void StreamPublisher::flush() {
  if (batch_.frames.empty()) return;
  batch_.seq = seq_++;
  std::vector<std::uint8_t> bytes = encode_batch(batch_);
  const std::size_t frames = batch_.frames.size();
  batch_.frames.clear();
  // The broker may be away (libmosquitto reconnects in the background with
  // back-off). After a reconnect libmosquitto resends what the broker never
  // acknowledged, and a batch handed to it while that resend is under way
  // can reach the broker first: a collector would see the newest frames,
  // count the resent ones as a gap and merge them late. So from a disconnect
  // (or a reconnect seen) until the client has caught up, batches wait here
  // in order. A batch that can be neither sent nor kept is lost and counted.
  const bool holding = opt_.qos > 0 && (!held_.empty() || !client_->connected() ||
                                        client_->connects() != seen_connects_);
  const std::uint64_t unacknowledged = client_->published() - client_->acknowledged();
  if (opt_.qos > 0 && unacknowledged + held_.size() >= opt_.max_backlog_messages) {
    lost_ += frames;
  } else if (holding) {
    held_.emplace_back(std::move(bytes), frames);
  } else {
    try {
      client_->publish(orientation_topic(opt_.hub_id), bytes, opt_.qos);
    } catch (const MqttError&) {
      lost_ += frames;
    }
  }
  if (holding) release_held();
}

void StreamPublisher::release_held() {
  if (!client_->connected() || client_->published() != client_->acknowledged()) return;
  seen_connects_ = client_->connects();
  while (!held_.empty()) {
    try {
      client_->publish(orientation_topic(opt_.hub_id), held_.front().first, opt_.qos);
    } catch (const MqttError&) {
      lost_ += held_.front().second;
    }
    held_.pop_front();
  }
}

bool StreamPublisher::wait_acknowledged(std::chrono::milliseconds timeout) {
  flush();
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!held_.empty() || client_->connects() != seen_connects_) {
    release_held();
    if (held_.empty() && client_->connects() == seen_connects_) break;
    if (std::chrono::steady_clock::now() >= deadline) return false;
    (void)client_->wait_acknowledged(std::chrono::milliseconds(10));
  }
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
      deadline - std::chrono::steady_clock::now());
  return client_->wait_acknowledged(std::max(left, std::chrono::milliseconds(0)));
}

}  // namespace mimu::net
