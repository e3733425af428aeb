#include "mimu/net/stream_publisher.hpp"

#include <fmt/format.h>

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
  const auto bytes = encode_batch(batch_);
  // The broker may be away (libmosquitto reconnects in the background with
  // back-off): a batch that cannot be sent or kept is lost and counted; the
  // next one is tried anew.
  const bool backlog_full =
      opt_.qos > 0 && client_->published() - client_->acknowledged() >= opt_.max_backlog_messages;
  if (backlog_full) {
    lost_ += batch_.frames.size();
  } else {
    try {
      client_->publish(orientation_topic(opt_.hub_id), bytes, opt_.qos);
    } catch (const MqttError&) {
      lost_ += batch_.frames.size();
    }
  }
  batch_.frames.clear();
}

bool StreamPublisher::wait_acknowledged(std::chrono::milliseconds timeout) {
  flush();
  return client_->wait_acknowledged(timeout);
}

}  // namespace mimu::net
