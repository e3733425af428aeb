// The messages between the hub and a plugin host process, over one
// AF_UNIX stream socket: u32 body length, u8 type, body. Numbers are in
// the machine's own byte order (both ends are the same build on the same
// machine); every length is bounded and checked on decoding, since the
// process at the other end runs a plugin the hub does not trust.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mimu/hub/plugins/plugin_abi.h"
#include "mimu/hub/plugins/plugin_instance.hpp"

namespace mimu::hub::plugin_wire {

enum class Type : std::uint8_t {
  kLoad = 1,        // hub -> host: path, config, node count, rate
  kLoaded = 2,      // host -> hub: name, version, description
  kLoadFailed = 3,  // host -> hub: the message
  kFrame = 4,       // hub -> host: one frame
  kValues = 5,      // host -> hub: the frame's tick, its values or an error
};

constexpr std::size_t kMaxBody = 2 << 20;      // a message larger than this is malformed
constexpr std::size_t kMaxNodes = 4096;        // per frame
constexpr std::size_t kMaxValues = 4096;       // per frame
constexpr std::size_t kMaxText = 4096;         // a name, message, path or config
constexpr std::size_t kMaxConfig = 64 * 1024;  // a plugin's JSON configuration

struct Message {
  Type type{};
  std::string body;
};

/// Appends one message to `out`.
void append(std::string& out, Type type, std::string_view body);

/// Takes one complete message off the front of `in`: nullopt when more bytes
/// are needed; throws std::runtime_error for a malformed stream.
std::optional<Message> take(std::string& in);

struct Load {
  std::string name, path, config;
  std::uint64_t node_count = 0;
  double rate_hz = 0;
};
std::string encode_load(const Load& l);
Load decode_load(std::string_view body);

struct Loaded {
  std::string name, version, description;
};
std::string encode_loaded(const Loaded& l);
Loaded decode_loaded(std::string_view body);

/// A frame as the plugin sees it; `nodes` point into `storage`.
struct FrameView {
  mimu_plugin_frame frame{};
  std::vector<mimu_plugin_node> storage;
};
std::string encode_frame(const mimu_plugin_frame& f);
void decode_frame(std::string_view body, FrameView& out);

struct Values {
  std::uint64_t tick = 0;
  std::string error;  // empty: the values are valid
  std::vector<EmittedValue> values;
};
std::string encode_values(const Values& v);
/// Also checks every value's node against `node_count` and its name.
Values decode_values(std::string_view body, std::size_t node_count);

}  // namespace mimu::hub::plugin_wire
