#include "mimu/hub/plugins/plugin_wire.hpp"

#include <cstring>
#include <stdexcept>

namespace mimu::hub::plugin_wire {

namespace {

template <class T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

void put_text(std::string& out, std::string_view s, std::size_t max) {
  if (s.size() > max) s = s.substr(0, max);
  put(out, static_cast<std::uint32_t>(s.size()));
  out.append(s);
}

// Reads fields off a message body; any read past its end is a malformed message.
class Reader {
 public:
  explicit Reader(std::string_view b) : b_(b) {}
  template <class T>
  T get() {
    T v{};
    need(sizeof v);
    std::memcpy(&v, b_.data(), sizeof v);
    b_.remove_prefix(sizeof v);
    return v;
  }
  std::string text(std::size_t max) {
    const auto n = get<std::uint32_t>();
    if (n > max) throw std::runtime_error("plugin host: a text field is too long");
    need(n);
    std::string s(b_.substr(0, n));
    b_.remove_prefix(n);
    return s;
  }
  std::string_view bytes(std::size_t n) {
    need(n);
    const auto s = b_.substr(0, n);
    b_.remove_prefix(n);
    return s;
  }
  void done() const {
    if (!b_.empty()) throw std::runtime_error("plugin host: trailing bytes in a message");
  }

 private:
  void need(std::size_t n) const {
    if (b_.size() < n) throw std::runtime_error("plugin host: a message is cut short");
  }
  std::string_view b_;
};

}  // namespace

void append(std::string& out, Type type, std::string_view body) {
  put(out, static_cast<std::uint32_t>(body.size()));
  put(out, static_cast<std::uint8_t>(type));
  out.append(body);
}

std::optional<Message> take(std::string& in) {
  constexpr std::size_t kHeader = 5;
  if (in.size() < kHeader) return std::nullopt;
  std::uint32_t n = 0;
  std::memcpy(&n, in.data(), sizeof n);
  if (n > kMaxBody)
    throw std::runtime_error("plugin host: a message of " + std::to_string(n) +
                             " bytes is over the limit");
  const auto t = static_cast<std::uint8_t>(in[4]);
  if (t < 1 || t > 5) throw std::runtime_error("plugin host: unknown message type");
  if (in.size() < kHeader + n) return std::nullopt;
  Message m{static_cast<Type>(t), in.substr(kHeader, n)};
  in.erase(0, kHeader + n);
  return m;
}

std::string encode_load(const Load& l) {
  std::string b;
  put_text(b, l.name, kMaxText);
  put_text(b, l.path, kMaxText);
  put_text(b, l.config, kMaxConfig);
  put(b, l.node_count);
  put(b, l.rate_hz);
  return b;
}

Load decode_load(std::string_view body) {
  Reader r(body);
  Load l;
  l.name = r.text(kMaxText);
  l.path = r.text(kMaxText);
  l.config = r.text(kMaxConfig);
  l.node_count = r.get<std::uint64_t>();
  l.rate_hz = r.get<double>();
  r.done();
  if (l.node_count > kMaxNodes) throw std::runtime_error("plugin host: too many nodes");
  return l;
}

std::string encode_loaded(const Loaded& l) {
  std::string b;
  put_text(b, l.name, kMaxText);
  put_text(b, l.version, kMaxText);
  put_text(b, l.description, kMaxText);
  return b;
}

Loaded decode_loaded(std::string_view body) {
  Reader r(body);
  Loaded l;
  l.name = r.text(kMaxText);
  l.version = r.text(kMaxText);
  l.description = r.text(kMaxText);
  r.done();
  return l;
}

std::string encode_frame(const mimu_plugin_frame& f) {
  std::string b;
  b.reserve(40 + f.node_count * sizeof(mimu_plugin_node));
  put(b, f.tick);
  put(b, f.time_ns);
  put(b, f.rate_hz);
  put(b, static_cast<std::uint64_t>(f.node_count));
  b.append(reinterpret_cast<const char*>(f.nodes), f.node_count * sizeof(mimu_plugin_node));
  return b;
}

void decode_frame(std::string_view body, FrameView& out) {
  Reader r(body);
  out.frame.tick = r.get<std::uint64_t>();
  out.frame.time_ns = r.get<std::int64_t>();
  out.frame.rate_hz = r.get<double>();
  const auto n = r.get<std::uint64_t>();
  if (n > kMaxNodes) throw std::runtime_error("plugin host: too many nodes in a frame");
  const std::string_view nodes = r.bytes(n * sizeof(mimu_plugin_node));
  r.done();
  out.storage.resize(n);
  if (n > 0) std::memcpy(out.storage.data(), nodes.data(), nodes.size());
  out.frame.node_count = n;
  out.frame.nodes = out.storage.data();
}

std::string encode_values(const Values& v) {
  std::string b;
  put(b, v.tick);
  put(b, static_cast<std::uint8_t>(v.error.empty() ? 0 : 1));
  if (!v.error.empty()) {
    put_text(b, v.error, kMaxText);
    return b;
  }
  put(b, static_cast<std::uint32_t>(v.values.size()));
  for (const auto& e : v.values) {
    put(b, static_cast<std::int32_t>(e.node));
    put(b, e.value);
    put_text(b, e.name, kMaxText);
  }
  return b;
}

Values decode_values(std::string_view body, std::size_t node_count) {
  Reader r(body);
  Values v;
  v.tick = r.get<std::uint64_t>();
  if (r.get<std::uint8_t>() != 0) {
    v.error = r.text(kMaxText);
    if (v.error.empty()) v.error = "failed without a message";
    r.done();
    return v;
  }
  const auto n = r.get<std::uint32_t>();
  if (n > kMaxValues) throw std::runtime_error("plugin host: too many values in one frame");
  v.values.reserve(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    EmittedValue e;
    e.node = r.get<std::int32_t>();
    e.value = r.get<double>();
    e.name = r.text(kMaxText);
    if (e.name.empty()) throw std::runtime_error("plugin host: a value without a name");
    if (e.node < -1 || e.node >= static_cast<std::int64_t>(node_count))
      throw std::runtime_error("plugin host: a value for node " + std::to_string(e.node) +
                               " of a chain of " + std::to_string(node_count));
    v.values.push_back(std::move(e));
  }
  r.done();
  return v;
}

}  // namespace mimu::hub::plugin_wire
