// libFuzzer target for the hub's whole session, not only its decoders: one
// in-process hub (one simulated node at 1 kHz, the built-in plugins, a
// recording folder, a web folder) serves on 127.0.0.1; each input is the
// byte stream of one client connection, sent over TCP to the real server
// (binary protocol or HTTP, told apart by the server as always), then the
// client's half is closed and everything the hub answers is read. So the
// sniffer, both session types, the control handler, recording, plugins and
// the reply encoding all run on fuzzed input. The hub must never crash, and
// every binary-protocol reply it sends must be a well-framed message whose
// JSON parses (valid UTF-8).
// Built with clang++-14 -fsanitize=fuzzer,address,undefined (fuzz/CMakeLists.txt).
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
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

namespace fs = std::filesystem;
using namespace mimu::hub;

namespace {

// The token the seed corpus (fuzz/session_corpus) uses, so that the fuzzer
// reaches the requests that need it.
constexpr const char* kToken = "0f3c9a7e21b84d6f9e0a5c3b7d1f2e48";

std::unique_ptr<Hub> g_hub;
fs::path g_dir;
std::uint64_t g_inputs = 0;

void start_hub() {
  g_dir = fs::temp_directory_path() / ("mimu_session_fuzz_" + std::to_string(getpid()));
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
  std::atexit([] {
    g_hub.reset();
    std::error_code ec;
    fs::remove_all(g_dir, ec);
  });
}

int connect_hub() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(g_hub->port());
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    std::perror("session fuzzer: connect to the hub");
    std::abort();  // the hub stopped listening: that is a finding
  }
  return fd;
}

bool looks_like_http(const std::uint8_t* d, std::size_t n) {
  static const char* methods[] = {"GET ", "POST", "PUT ", "HEAD", "DELE", "OPTI", "PATC"};
  if (n < 4) return false;
  for (const char* m : methods)
    if (std::memcmp(d, m, 4) == 0) return true;
  return false;
}

// Every complete message the hub sent must be well framed, and its JSON
// must parse: an encoder that let invalid UTF-8 through fails here.
void check_protocol_replies(const std::string& out) {
  std::string_view rest = out;
  for (;;) {
    const auto r = proto::decode_message(rest, proto::kMaxHubMessage);
    if (r.status == proto::DecodeResult::Status::kNeedMore) return;  // cut by our close
    if (r.status == proto::DecodeResult::Status::kError) {
      std::fprintf(stderr, "session fuzzer: the hub sent a malformed message: %s\n",
                   r.error.c_str());
      std::abort();
    }
    const auto t = r.message.type;
    if (t != proto::MsgType::kData) {
      const auto j = nlohmann::json::parse(r.message.payload, nullptr, false);
      if (j.is_discarded() || !j.is_object()) {
        std::fprintf(stderr, "session fuzzer: the hub sent a message that is not a JSON object\n");
        std::abort();
      }
    }
    rest.remove_prefix(r.consumed);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  start_hub();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const int fd = connect_hub();
  std::size_t off = 0;
  while (off < size) {
    const ssize_t n = ::send(fd, data + off, size - off, MSG_NOSIGNAL);
    if (n <= 0) break;  // the hub closed on malformed input
    off += static_cast<std::size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  // Read until the hub closes, 20 ms without a byte (a request still
  // waiting for its body) or 200 ms in all (an event stream, a subscription).
  std::string out;
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
  while (std::chrono::steady_clock::now() < until) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) break;
    char buf[16384];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    if (out.size() > (8u << 20)) break;
  }
  ::close(fd);
  if (!looks_like_http(data, size)) check_protocol_replies(out);
  // Keep the recording folder small: whatever the inputs started is stopped.
  if (++g_inputs % 2000 == 0) {
    try {
      (void)g_hub->control().stop_recording();
    } catch (...) {
    }
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(g_dir / "rec", ec)) fs::remove(e.path(), ec);
  }
  return 0;
}
