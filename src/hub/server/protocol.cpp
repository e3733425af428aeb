// Pure encoders and decoders of the hub protocol (no fmt, no sockets: the
// fuzzer builds this file alone with clang).
#include "mimu/hub/server/protocol.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace mimu::hub::proto {

namespace {

void put_u8(std::string& o, std::uint8_t v) {
  o.push_back(static_cast<char>(v));
}
void put_u16(std::string& o, std::uint16_t v) {
  for (int i = 0; i < 2; ++i) o.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void put_u32(std::string& o, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) o.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void put_u64(std::string& o, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) o.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void put_f32(std::string& o, double v) {
  const float f = static_cast<float>(v);
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  put_u32(o, u);
}

/// Reads little-endian fields from a payload; every read is bounds-checked.
class Reader {
 public:
  explicit Reader(std::string_view b) : b_(b) {}
  std::uint64_t uint(int bytes) {
    if (pos_ + static_cast<std::size_t>(bytes) > b_.size())
      throw std::invalid_argument("data message truncated");
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i)
      v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b_[pos_ + i])) << (8 * i);
    pos_ += static_cast<std::size_t>(bytes);
    return v;
  }
  float f32() {
    const auto u = static_cast<std::uint32_t>(uint(4));
    float f;
    std::memcpy(&f, &u, 4);
    return f;
  }
  std::size_t left() const { return b_.size() - pos_; }

 private:
  std::string_view b_;
  std::size_t pos_ = 0;
};

nlohmann::json parse_object(std::string_view payload, const char* what) {
  nlohmann::json j = nlohmann::json::parse(payload.begin(), payload.end(), nullptr, false);
  if (j.is_discarded()) throw std::invalid_argument(std::string(what) + ": not valid JSON");
  if (!j.is_object()) throw std::invalid_argument(std::string(what) + ": not a JSON object");
  return j;
}

}  // namespace

bool is_known_type(std::uint8_t t) {
  switch (static_cast<MsgType>(t)) {
    case MsgType::kHello:
    case MsgType::kRequest:
    case MsgType::kReply:
    case MsgType::kError:
    case MsgType::kData:
    case MsgType::kDerived:
    case MsgType::kNotice:
      return true;
  }
  return false;
}

DecodeResult decode_message(std::string_view bytes, std::uint32_t max_size) {
  DecodeResult r;
  if (bytes.size() < 4) return r;
  std::uint32_t len = 0;
  for (int i = 0; i < 4; ++i)
    len |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i])) << (8 * i);
  if (len == 0) {
    r.status = DecodeResult::Status::kError;
    r.error = "message length 0 (a message holds at least its type byte)";
    return r;
  }
  if (len > max_size) {
    r.status = DecodeResult::Status::kError;
    r.error = "message of " + std::to_string(len) + " bytes exceeds the maximum of " +
              std::to_string(max_size);
    return r;
  }
  if (bytes.size() >= 5 && !is_known_type(static_cast<std::uint8_t>(bytes[4]))) {
    r.status = DecodeResult::Status::kError;
    r.error = "unknown message type " + std::to_string(static_cast<unsigned char>(bytes[4]));
    return r;
  }
  if (bytes.size() < 4 + static_cast<std::size_t>(len)) return r;
  r.status = DecodeResult::Status::kMessage;
  r.consumed = 4 + static_cast<std::size_t>(len);
  r.message.type = static_cast<MsgType>(bytes[4]);
  r.message.payload.assign(bytes.substr(5, len - 1));
  return r;
}

void append_message(std::string& out, MsgType type, std::string_view payload) {
  put_u32(out, static_cast<std::uint32_t>(payload.size() + 1));
  put_u8(out, static_cast<std::uint8_t>(type));
  out.append(payload);
}

std::string encode_message(MsgType type, std::string_view payload) {
  std::string out;
  append_message(out, type, payload);
  return out;
}

std::string dump_json(const nlohmann::json& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

Hello parse_hello(std::string_view payload) {
  const nlohmann::json j = parse_object(payload, "hello");
  Hello h;
  const auto p = j.find("protocol");
  if (p == j.end() || !p->is_string() || p->get<std::string>() != kProtocolName)
    throw std::invalid_argument(std::string("hello: field 'protocol' must be \"") + kProtocolName +
                                "\"");
  const auto v = j.find("version");
  if (v == j.end() || !v->is_number_integer())
    throw std::invalid_argument("hello: field 'version' must be an integer");
  h.version = v->get<int>();
  if (const auto c = j.find("client"); c != j.end()) {
    if (!c->is_string()) throw std::invalid_argument("hello: field 'client' must be a string");
    h.client = safe_text(c->get<std::string>(), 64);
  }
  if (const auto t = j.find("token"); t != j.end()) {
    if (!t->is_string()) throw std::invalid_argument("hello: field 'token' must be a string");
    h.token = t->get<std::string>();
  }
  return h;
}

const std::vector<std::string>& request_ops() {
  static const std::vector<std::string> ops = {"ping",
                                               "status",
                                               "list_nodes",
                                               "start",
                                               "stop",
                                               "set_rate",
                                               "set_filter",
                                               "get_calibration",
                                               "set_calibration",
                                               "record_start",
                                               "record_stop",
                                               "plugin_load",
                                               "plugin_unload",
                                               "plugin_list",
                                               "plugin_available",
                                               "subscribe",
                                               "unsubscribe",
                                               "body",
                                               "body_calibrate",
                                               "heading_reset",
                                               "mag_calibrate"};
  return ops;
}

bool op_needs_token(const std::string& op) {
  static const std::vector<std::string> changing = {
      "start",           "stop",           "set_rate",      "set_filter",
      "set_calibration", "record_start",   "record_stop",   "plugin_load",
      "plugin_unload",   "body_calibrate", "heading_reset", "mag_calibrate"};
  return std::find(changing.begin(), changing.end(), op) != changing.end();
}

Request parse_request(std::string_view payload) {
  Request r;
  r.body = parse_object(payload, "request");
  const auto id = r.body.find("id");
  if (id != r.body.end()) {
    if (!id->is_number_integer())
      throw std::invalid_argument("request: field 'id' must be an integer");
    r.id = id->get<std::int64_t>();
  }
  const auto op = r.body.find("op");
  if (op == r.body.end() || !op->is_string())
    throw std::invalid_argument("request: field 'op' must be a string");
  r.op = op->get<std::string>();
  const auto& ops = request_ops();
  if (std::find(ops.begin(), ops.end(), r.op) == ops.end())
    throw std::invalid_argument("request: unknown op '" + safe_text(r.op, 64) + "'");
  return r;
}

std::optional<Stream> stream_from_name(std::string_view name) {
  if (name == "raw") return Stream::kRaw;
  if (name == "calibrated") return Stream::kCalibrated;
  if (name == "orientation") return Stream::kOrientation;
  return std::nullopt;
}

const char* stream_name(Stream s) {
  switch (s) {
    case Stream::kRaw:
      return "raw";
    case Stream::kCalibrated:
      return "calibrated";
    case Stream::kOrientation:
      return "orientation";
  }
  return "?";
}

std::size_t data_node_bytes(Stream s) {
  return kDataNodeHeaderBytes + (s == Stream::kOrientation ? 4 * 4 + 4 : 9 * 4);
}

void append_data(std::string& out, const Frame& f, Stream stream,
                 const std::vector<std::uint16_t>& nodes, std::uint32_t subscription,
                 std::uint32_t dropped) {
  const std::size_t count = nodes.empty() ? f.nodes.size() : nodes.size();
  const std::size_t payload = kDataHeaderBytes + count * data_node_bytes(stream);
  put_u32(out, static_cast<std::uint32_t>(payload + 1));
  put_u8(out, static_cast<std::uint8_t>(MsgType::kData));
  put_u32(out, subscription);
  put_u8(out, static_cast<std::uint8_t>(stream));
  put_u8(out, 0);
  put_u16(out, static_cast<std::uint16_t>(count));
  put_u64(out, f.tick);
  put_u64(out, static_cast<std::uint64_t>(f.time_ns));
  put_f32(out, f.rate_hz);
  put_u32(out, dropped);
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t i = nodes.empty() ? k : nodes[k];
    const NodeFrame& n = f.nodes[i];
    put_u16(out, static_cast<std::uint16_t>(i));
    put_u8(out, static_cast<std::uint8_t>(n.raw.status));
    put_u8(out, static_cast<std::uint8_t>((n.fresh ? 1 : 0) | (n.raw.has_mag ? 2 : 0)));
    put_u16(out, n.raw.counter);
    put_u16(out, 0);
    put_u64(out, static_cast<std::uint64_t>(n.raw.device_time_ns));
    put_u64(out, static_cast<std::uint64_t>(n.raw.receive_time_ns));
    switch (stream) {
      case Stream::kRaw:
        for (const auto* v : {&n.raw.gyr, &n.raw.acc, &n.raw.mag})
          for (int a = 0; a < 3; ++a) put_f32(out, (*v)[a]);
        break;
      case Stream::kCalibrated:
        for (const auto* v : {&n.gyr, &n.acc, &n.mag})
          for (int a = 0; a < 3; ++a) put_f32(out, (*v)[a]);
        break;
      case Stream::kOrientation:
        for (int a = 0; a < 4; ++a) put_f32(out, n.quat[a]);
        put_u32(out, n.filter_flags);
        break;
    }
  }
}

DataMessage decode_data(std::string_view payload) {
  Reader r(payload);
  DataMessage m;
  m.subscription = static_cast<std::uint32_t>(r.uint(4));
  const auto stream = static_cast<std::uint8_t>(r.uint(1));
  if (stream < 1 || stream > 3)
    throw std::invalid_argument("data message: unknown stream " + std::to_string(stream));
  m.stream = static_cast<Stream>(stream);
  (void)r.uint(1);
  const auto count = static_cast<std::size_t>(r.uint(2));
  m.tick = r.uint(8);
  m.time_ns = static_cast<std::int64_t>(r.uint(8));
  m.rate_hz = r.f32();
  m.dropped = static_cast<std::uint32_t>(r.uint(4));
  if (r.left() != count * data_node_bytes(m.stream))
    throw std::invalid_argument("data message: " + std::to_string(r.left()) +
                                " bytes of node data for " + std::to_string(count) + " nodes");
  m.nodes.resize(count);
  for (auto& n : m.nodes) {
    n.index = static_cast<std::uint16_t>(r.uint(2));
    const auto st = static_cast<std::uint8_t>(r.uint(1));
    if (st > 3)
      throw std::invalid_argument("data message: unknown node status " + std::to_string(st));
    n.status = static_cast<NodeStatus>(st);
    const auto bits = r.uint(1);
    n.fresh = (bits & 1) != 0;
    n.has_mag = (bits & 2) != 0;
    n.counter = static_cast<std::uint16_t>(r.uint(2));
    (void)r.uint(2);
    n.device_time_ns = static_cast<std::int64_t>(r.uint(8));
    n.receive_time_ns = static_cast<std::int64_t>(r.uint(8));
    if (m.stream == Stream::kOrientation) {
      for (int a = 0; a < 4; ++a) n.v[a] = r.f32();
      n.filter_flags = static_cast<std::uint32_t>(r.uint(4));
    } else {
      for (int a = 0; a < 9; ++a) n.v[a] = r.f32();
    }
  }
  return m;
}

}  // namespace mimu::hub::proto
