// libFuzzer target for the hub's whole session, not only its decoders: one
// in-process hub (one simulated node at 1 kHz, the built-in plugins, a
// recording folder, a web folder) whose control handler and pipeline a
// second, fuzzer-driven server core shares. Each input is the byte stream of
// one client connection: it is written into one end of a socket pair whose
// other end becomes the session's socket, handed to the same session code
// the server's sniffer starts (binary protocol or HTTP, told apart by the
// first 4 bytes as the server does). The fuzzer thread then runs the I/O
// context until nothing is ready, reads what the session answered and
// closes it. No TCP handshake, no I/O thread, no read deadlines: the
// sniffer's choice, both session types, the control handler, recording,
// plugins and the reply encoding run on fuzzed input at thousands of inputs
// per second. The hub must never crash, and every binary-protocol reply it
// sends must be a well-framed message whose JSON parses (valid UTF-8); every
// HTTP answer must start with a status line.
// Built with clang++-14 -fsanitize=fuzzer,address,undefined (fuzz/CMakeLists.txt).
#include <fcntl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "mimu/hub/hub.hpp"
#include "mimu/hub/server/protocol.hpp"
#include "server_impl.hpp"

namespace fs = std::filesystem;
using namespace mimu::hub;

namespace {

// The token the seed corpus (fuzz/session_corpus) uses, so that the fuzzer
// reaches the requests that need it.
constexpr const char* kToken = "0f3c9a7e21b84d6f9e0a5c3b7d1f2e48";

std::unique_ptr<Hub> g_hub;
std::shared_ptr<BuiltinPlugins> g_plugins;
std::unique_ptr<HubControl> g_control;
std::unique_ptr<Server::Impl> g_srv;
fs::path g_dir;
std::uint64_t g_inputs = 0;

// The hub's state between inputs: every input starts from the same hub, as
// libFuzzer assumes (an input's outcome must not depend on the ones before
// it). What a session changes beyond its own connection is put back: the
// plugins it loaded (they would otherwise pile up, each one more channel
// per tick and more text in every status and plugin_list reply), the
// recording it started, and the pipeline's running state, rate and filter
// (a rate or filter change the next tick has still to apply shows in the
// status only then: it is put back after the next input).
struct HubState {
  bool running = true;
  double rate_hz = 0;
  std::string filter;
};
HubState g_initial;

void restore_hub() {
  for (const auto& p : g_plugins->list()) {
    try {
      g_plugins->unload(p.at("id").get<std::string>());
    } catch (const std::runtime_error&) {
      // A test_fail instance the pipeline has unloaded meanwhile.
    }
  }
  if (g_control->recording()) (void)g_control->stop_recording();
  Pipeline& pl = g_hub->pipeline();
  const PipelineStatus st = pl.status();
  if (st.filter != g_initial.filter) pl.set_filter(g_initial.filter);
  if (st.rate_hz != g_initial.rate_hz) pl.set_rate(g_initial.rate_hz);
  if (st.running != g_initial.running) pl.set_running(g_initial.running);
}

void start_hub() {
  // In memory where the system has it: a recording's stop fsyncs its file,
  // which on a disk costs milliseconds per input and tests nothing more.
  const fs::path tmp =
      fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
  g_dir = tmp / ("mimu_session_fuzz_" + std::to_string(getpid()));
  fs::create_directories(g_dir / "web");
  fs::create_directories(g_dir / "rec");
  { std::ofstream(g_dir / "web" / "index.html") << "<!doctype html><title>fuzz</title>\n"; }
  HubOptions o;
  o.sim.nodes = 1;
  o.sim.rate_hz = 1000;
  o.sim.loop_s = 2;
  o.server.port = 0;
  o.server.web_dir = g_dir / "web";
  o.server.hello_timeout_s = 2;
  o.server.idle_timeout_s = 2;
  o.token = kToken;
  o.record_dir = g_dir / "rec";
  g_hub = std::make_unique<Hub>(o);
  g_hub->start();
  // The fuzzer's own control handler on the hub's pipeline, the same as the
  // hub's but for one thing: a set_rate or set_filter reply does not wait
  // for the change to take effect (up to 20 ms at 100 Hz per request, the
  // time most of these inputs took), it answers "applied": false at once.
  ControlOptions co;
  co.token = kToken;
  co.record_dir = o.record_dir;
  co.apply_wait = std::chrono::milliseconds(0);
  g_plugins = std::make_shared<BuiltinPlugins>();
  g_control = std::make_unique<HubControl>(g_hub->pipeline(), g_plugins, co);
  // The fuzzer's own server core: the hub's options and pipeline, that
  // control handler, its I/O context run by this thread only.
  g_srv = std::make_unique<Server::Impl>(*g_control, g_hub->pipeline(), o.server);
  const PipelineStatus st = g_hub->pipeline().status();
  g_initial = {st.running, st.rate_hz, st.filter};
  std::atexit([] {
    g_srv.reset();
    g_control.reset();
    g_plugins.reset();
    g_hub.reset();
    std::error_code ec;
    fs::remove_all(g_dir, ec);
  });
}

bool looks_like_http(const std::uint8_t* d, std::size_t n) {
  static const char* methods[] = {"GET ", "POST", "PUT ", "HEAD", "DELE", "OPTI", "PATC"};
  if (n < 4) return false;
  for (const char* m : methods)
    if (std::memcmp(d, m, 4) == 0) return true;
  return false;
}

[[noreturn]] void finding(const char* what) {
  std::fprintf(stderr, "session fuzzer: %s\n", what);
  std::abort();
}

// Every complete message the hub sent must be well framed, and its JSON
// must parse: an encoder that let invalid UTF-8 through fails here.
void check_protocol_replies(const std::string& out) {
  std::string_view rest = out;
  for (;;) {
    const auto r = proto::decode_message(rest, proto::kMaxHubMessage);
    if (r.status == proto::DecodeResult::Status::kNeedMore) return;  // cut by our close
    if (r.status == proto::DecodeResult::Status::kError)
      finding("the hub sent a malformed message");
    if (r.message.type != proto::MsgType::kData) {
      const auto j = nlohmann::json::parse(r.message.payload, nullptr, false);
      if (j.is_discarded() || !j.is_object()) finding("the hub sent a message that is not JSON");
    }
    rest.remove_prefix(r.consumed);
  }
}

// Reads what is waiting on the client's end without blocking.
bool drain(int fd, std::string& out) {
  bool got = false;
  char buf[16384];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) return got;
    got = true;
    if (out.size() < (8u << 20)) out.append(buf, static_cast<std::size_t>(n));
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  start_hub();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // Fewer than 4 bytes: the sniffer waits for more, then its deadline closes
  // the connection unread; there is no session to drive.
  if (size < 4) return 0;
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) finding("socketpair failed");
  const int client = sv[1];
  // Room for a whole input, so that writing it never blocks this thread.
  const int room = 1 << 20;
  (void)::setsockopt(client, SOL_SOCKET, SO_SNDBUF, &room, sizeof room);
  (void)::setsockopt(sv[0], SOL_SOCKET, SO_RCVBUF, &room, sizeof room);
  std::size_t off = 4;
  while (off < size) {
    const ssize_t n = ::send(client, data + off, size - off, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n <= 0) break;
    off += static_cast<std::size_t>(n);
  }
  ::shutdown(client, SHUT_WR);

  Server::Impl& srv = *g_srv;
  srv.io.restart();
  {
    ConnectionSlot slot = srv.take_slot();
    if (!slot) finding("a connection slot leaked");
    tcp::socket s(srv.io);
    boost::system::error_code ec;
    s.assign(tcp::v4(), sv[0], ec);
    if (ec) finding("cannot hand the socket pair to asio");
    std::string prefix(reinterpret_cast<const char*>(data), 4);
    // The sniffer's own choice, as in server.cpp.
    try {
      if (looks_like_http(data, size))
        start_http_session(srv, std::move(s), std::move(prefix), std::move(slot));
      else
        start_protocol_session(srv, std::move(s), std::move(prefix), std::move(slot));
    } catch (const std::exception&) {
      // What the sniffer catches and counts: not a crash.
    }
  }
  // Run the session until it has nothing left to do now (its requests
  // answered; timers and frames still pending), reading its answers.
  std::string out;
  for (int round = 0; round < 64; ++round) {
    const std::size_t ran = srv.io.poll();
    const bool got = drain(client, out);
    if (ran == 0 && !got) break;
  }
  // Then it is closed, as the server closes it on stop, and the aborted
  // handlers run.
  std::vector<std::shared_ptr<Closable>> live;
  {
    std::lock_guard lock(srv.sessions_mutex);
    for (auto& w : srv.sessions)
      if (auto p = w.lock()) live.push_back(p);
    srv.sessions.clear();
  }
  for (auto& p : live) p->close_now();
  live.clear();
  srv.io.poll();
  drain(client, out);
  ::close(client);
  if (looks_like_http(data, size)) {
    if (!out.empty() && out.rfind("HTTP/1.1 ", 0) != 0)
      finding("an HTTP answer without status line");
  } else {
    check_protocol_replies(out);
  }
  restore_hub();
  // Keep the recording folder small.
  if (++g_inputs % 2000 == 0) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(g_dir / "rec", ec)) fs::remove(e.path(), ec);
  }
  return 0;
}
