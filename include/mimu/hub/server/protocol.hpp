// The hub's wire protocol, version 1 (docs/protocol.md): length-prefixed
// messages on one TCP connection, a 4-byte little-endian length (of type and
// payload) then a 1-byte type; JSON for hello, control requests and replies,
// compact little-endian binary for data. Everything here is a pure function
// over bytes (no sockets, no hub state), so that libFuzzer can drive it
// (fuzz/protocol_fuzzer.cpp) and the client library shares it.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mimu/hub/acquisition/frame.hpp"
#include "mimu/hub/acquisition/safe_text.hpp"

namespace mimu::hub::proto {

inline constexpr int kVersion = 1;
inline constexpr const char* kProtocolName = "mimu-hub";
/// Hard maximum of one message (type + payload) from a client.
inline constexpr std::uint32_t kMaxClientMessage = 64 * 1024;
/// Hard maximum of one message from the hub (a data message of a long chain).
inline constexpr std::uint32_t kMaxHubMessage = 16 * 1024 * 1024;

enum class MsgType : std::uint8_t {
  kHello = 0x01,    // JSON, both ways, first message of each side
  kRequest = 0x02,  // JSON, client -> hub
  kReply = 0x03,    // JSON, hub -> client, answers one request (same id)
  kError = 0x04,    // JSON, hub -> client, then the hub closes the connection
  kData = 0x10,     // binary, hub -> client: one frame of one subscription
  kDerived = 0x11,  // JSON, hub -> client: plugin channel values of one frame
  kNotice = 0x12,   // JSON, hub -> client: events (plugin failed, ...)
};
bool is_known_type(std::uint8_t t);

struct Message {
  MsgType type = MsgType::kError;
  std::string payload;
};

struct DecodeResult {
  enum class Status { kNeedMore, kMessage, kError } status = Status::kNeedMore;
  std::size_t consumed = 0;  // bytes of the input that make up `message`
  Message message;
  std::string error;  // why the input is malformed (kError)
};

/// Decodes the first message in `bytes`. kNeedMore: a prefix of a valid
/// message; kError: the stream is malformed (length 0 or above `max_size`,
/// unknown type) and must be closed.
DecodeResult decode_message(std::string_view bytes, std::uint32_t max_size);

/// Appends one framed message to `out`.
void append_message(std::string& out, MsgType type, std::string_view payload);
std::string encode_message(MsgType type, std::string_view payload);

// ---- JSON messages ---------------------------------------------------------

/// Client text made safe to quote (hub/acquisition/safe_text.hpp).
using hub::safe_text;
/// `j` as JSON text; invalid UTF-8 anywhere in it becomes U+FFFD instead of
/// an exception (the reply paths must never throw).
std::string dump_json(const nlohmann::json& j);

/// A parsed client hello: {"protocol":"mimu-hub","version":1,"client":"...","token":"..."}.
struct Hello {
  int version = 0;
  std::string client;
  std::optional<std::string> token;
};
/// Throws std::invalid_argument naming the field for a bad hello.
Hello parse_hello(std::string_view payload);

/// A parsed request: {"id": <int>, "op": "<name>", ...}. The whole object is
/// kept for the handler, which checks the op's own fields.
struct Request {
  std::int64_t id = 0;
  std::string op;
  nlohmann::json body;
};
/// Throws std::invalid_argument naming the field for a bad request (not JSON,
/// not an object, missing or mistyped id/op, unknown op).
Request parse_request(std::string_view payload);
/// The control operations, and whether each needs the token.
const std::vector<std::string>& request_ops();
bool op_needs_token(const std::string& op);

// ---- Data messages ---------------------------------------------------------

enum class Stream : std::uint8_t { kRaw = 1, kCalibrated = 2, kOrientation = 3 };
std::optional<Stream> stream_from_name(std::string_view name);
const char* stream_name(Stream s);

/// One node of a data message (only the stream's values are meaningful).
struct DataNode {
  std::uint16_t index = 0;
  NodeStatus status = NodeStatus::kMissing;
  bool fresh = false, has_mag = false;
  std::uint16_t counter = 0;
  std::int64_t device_time_ns = 0, receive_time_ns = 0;
  float v[9] = {};  // raw or calibrated: gyr, acc, mag; orientation: w, x, y, z
  std::uint32_t filter_flags = 0;
};
struct DataMessage {
  std::uint32_t subscription = 0;
  Stream stream = Stream::kOrientation;
  std::uint64_t tick = 0;
  std::int64_t time_ns = 0;
  float rate_hz = 0;
  std::uint32_t dropped = 0;  // frames this subscription lost to a slow reader so far
  std::vector<DataNode> nodes;
};

inline constexpr std::size_t kDataHeaderBytes = 32;
inline constexpr std::size_t kDataNodeHeaderBytes = 24;
std::size_t data_node_bytes(Stream s);

/// Appends one framed data message holding `nodes` (indices into frame.nodes;
/// empty: all) to `out`.
void append_data(std::string& out, const Frame& frame, Stream stream,
                 const std::vector<std::uint16_t>& nodes, std::uint32_t subscription,
                 std::uint32_t dropped);
/// Throws std::invalid_argument for a payload of the wrong size or stream.
DataMessage decode_data(std::string_view payload);

}  // namespace mimu::hub::proto
