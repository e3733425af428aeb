// The hub under attack: each test starts a real `mimu hub` process and
// attacks it over 127.0.0.1 the way a hostile local process or a hostile web
// page would, then checks that the hub is still up and serving and that the
// attacker got nothing (no crash, no file, no unbounded memory, no lock-out).
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "helpers/raw_socket.hpp"
#include "mimu/hub/server/protocol.hpp"

namespace security_hub_test {

namespace fs = std::filesystem;
namespace proto = mimu::hub::proto;
using nlohmann::json;
using namespace std::chrono_literals;

namespace {

const std::string kToken = "0f3c9a7e21b84d6f9e0a5c3b7d1f2e48";

fs::path temp_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("mimu_security_" + std::to_string(getpid()) + "_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// A `mimu hub` child process; stdout and stderr go to files.
struct HubProcess {
  pid_t pid = -1;
  fs::path dir, out;
  std::uint16_t port = 0;

  HubProcess(const std::string& name, std::vector<std::string> extra, int max_fds = 0,
             bool wait_listening = true)
      : dir(temp_dir(name)), out(dir / "hub.out") {
    { std::ofstream(dir / "token.txt") << kToken << "\n"; }
    fs::create_directories(dir / "web");
    fs::create_directories(dir / "rec");
    { std::ofstream(dir / "web" / "index.html") << "<!doctype html><title>page</title>\n"; }
    std::vector<std::string> args = {MIMU_CLI_PATH,  "hub",
                                     "--port",       "0",
                                     "--nodes",      "2",
                                     "--rate",       "100",
                                     "--sim-loop",   "3",
                                     "--web-dir",    (dir / "web").string(),
                                     "--record-dir", (dir / "rec").string()};
    if (std::find(extra.begin(), extra.end(), "--token-file") == extra.end())
      extra.insert(extra.begin(), {"--token-file", (dir / "token.txt").string()});
    args.insert(args.end(), extra.begin(), extra.end());
    pid = fork();
    if (pid == 0) {
      if (max_fds > 0) {
        rlimit rl{static_cast<rlim_t>(max_fds), static_cast<rlim_t>(max_fds)};
        setrlimit(RLIMIT_NOFILE, &rl);
      }
      // Under AddressSanitizer freed memory sits in a quarantine (256 MB by
      // default) and counts in the RSS; without it the RSS is what the hub
      // keeps, which is what the memory bounds below are about.
      ::setenv("ASAN_OPTIONS", "quarantine_size_mb=0:detect_leaks=0", 1);
      std::FILE* f = std::freopen(out.c_str(), "w", stdout);
      std::FILE* g = std::freopen((dir / "hub.err").c_str(), "w", stderr);
      (void)f;
      (void)g;
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    if (!wait_listening) return;
    const std::regex re("listening on 127\\.0\\.0\\.1:([0-9]+)");
    const auto until = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < until && alive()) {
      std::smatch m;
      const std::string s = read_file(out);
      if (std::regex_search(s, m, re)) {
        port = static_cast<std::uint16_t>(std::stoi(m[1].str()));
        break;
      }
      std::this_thread::sleep_for(20ms);
    }
  }
  bool alive() {
    if (pid <= 0) return false;
    int st = 0;
    if (waitpid(pid, &st, WNOHANG) == pid) {
      exit_status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      pid = -1;
      return false;
    }
    return true;
  }
  int wait_exit(std::chrono::milliseconds timeout = 10s) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (alive() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(10ms);
    return alive() ? -1 : exit_status;
  }
  /// Resident memory of the hub in kB (VmRSS).
  long rss_kb() const {
    std::ifstream in("/proc/" + std::to_string(pid) + "/status");
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    return -1;
  }
  /// CPU time the hub has used (user + system), seconds.
  double cpu_s() const {
    std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::stringstream ss(s.substr(s.rfind(')') + 2));
    std::string f;
    std::vector<std::string> v;
    while (ss >> f) v.push_back(f);
    if (v.size() < 13) return -1;
    return static_cast<double>(std::stoll(v[11]) + std::stoll(v[12])) /
           static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  std::string err() const { return read_file(dir / "hub.err"); }
  ~HubProcess() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  int exit_status = -1;
};

using mimu::test::connect_to;
using mimu::test::send_all;

/// Reads what arrives within `timeout` or until the peer closes.
std::string read_some(int fd, std::chrono::milliseconds timeout, std::size_t enough = SIZE_MAX) {
  std::string out;
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until && out.size() < enough) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    char buf[8192];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

/// True if the peer has closed `fd` within `timeout`.
bool closed_by_peer(int fd, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) return true;
  }
  return false;
}

/// One HTTP request on its own connection; the whole response.
std::string http(std::uint16_t port, const std::string& req, int timeout_ms = 3000) {
  const int fd = connect_to(port);
  if (fd < 0) return "";
  send_all(fd, req);
  std::string out;
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < until) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    char buf[8192];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    const auto h = out.find("\r\n\r\n");
    const auto cl = out.find("Content-Length: ");
    if (h != std::string::npos && cl != std::string::npos && cl < h &&
        out.size() >= h + 4 + std::stoul(out.substr(cl + 16)))
      break;
  }
  ::close(fd);
  return out;
}

std::string get(std::uint16_t port, const std::string& target, const std::string& headers = "") {
  return http(port, "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + headers + "\r\n");
}

int status_code(const std::string& response) {
  if (response.rfind("HTTP/1.1 ", 0) != 0) return -1;
  return std::stoi(response.substr(9, 3));
}

std::string body_of(const std::string& response) {
  const auto h = response.find("\r\n\r\n");
  return h == std::string::npos ? "" : response.substr(h + 4);
}

/// The hub answers /api/status and a protocol hello: it is up and serving.
void expect_serving(HubProcess& hub) {
  ASSERT_TRUE(hub.alive()) << hub.err();
  const std::string r = get(hub.port, "/api/status");
  EXPECT_EQ(status_code(r), 200) << r.substr(0, 300);
  const int fd = connect_to(hub.port);
  ASSERT_GE(fd, 0);
  send_all(fd, proto::encode_message(proto::MsgType::kHello,
                                     R"({"protocol":"mimu-hub","version":1,"client":"check"})"));
  const std::string in = read_some(fd, 3s, 5);
  ::close(fd);
  ASSERT_GE(in.size(), 5u);
  EXPECT_EQ(static_cast<std::uint8_t>(in[4]), static_cast<std::uint8_t>(proto::MsgType::kHello));
}

std::string hello(const std::string& token = "") {
  json h = {{"protocol", "mimu-hub"}, {"version", 1}, {"client", "attacker"}};
  if (!token.empty()) h["token"] = token;
  return proto::encode_message(proto::MsgType::kHello, h.dump());
}

/// A protocol connection that said hello with the token (-1: no connection).
int connect_with_token(std::uint16_t port) {
  const int fd = connect_to(port);
  if (fd >= 0) send_all(fd, hello(kToken));
  return fd;
}

/// Every message in `bytes` (complete ones).
std::vector<proto::Message> messages(const std::string& bytes) {
  std::vector<proto::Message> out;
  std::string_view rest = bytes;
  for (;;) {
    const auto r = proto::decode_message(rest, proto::kMaxHubMessage);
    if (r.status != proto::DecodeResult::Status::kMessage) break;
    out.push_back(r.message);
    rest.remove_prefix(r.consumed);
  }
  return out;
}

}  // namespace

// One message with a multi-byte character where the hub cut its error text
// used to abort the hub (the JSON encoder threw on the split character).
TEST(SecurityHub, SplitUtf8InErrorTextsDoesNotCrashTheHub) {
  HubProcess hub("utf8", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  const std::string e_acute = "\xc3\xa9";
  {
    // An unknown op of 63 bytes then a 2-byte character: cut at 64 bytes.
    const int fd = connect_to(hub.port);
    send_all(fd, hello());
    send_all(fd,
             proto::encode_message(proto::MsgType::kRequest,
                                   R"({"id":1,"op":")" + std::string(63, 'a') + e_acute + R"("})"));
    const auto msgs = messages(read_some(fd, 2s));
    ::close(fd);
    ASSERT_EQ(msgs.size(), 2u);
    EXPECT_EQ(msgs[1].type, proto::MsgType::kError);
    const json e = json::parse(msgs[1].payload);  // valid JSON, valid UTF-8
    EXPECT_NE(e["error"].get<std::string>().find("unknown op"), std::string::npos);
  }
  {
    // A subscribe stream name of 31 bytes then the character: cut at 32.
    const int fd = connect_to(hub.port);
    send_all(fd, hello());
    send_all(fd, proto::encode_message(proto::MsgType::kRequest,
                                       R"({"id":2,"op":"subscribe","stream":")" +
                                           std::string(31, 'a') + e_acute + R"("})"));
    const auto msgs = messages(read_some(fd, 1s));
    ::close(fd);
    ASSERT_EQ(msgs.size(), 2u);
    EXPECT_EQ(msgs[1].type, proto::MsgType::kReply);
    EXPECT_FALSE(json::parse(msgs[1].payload).value("ok", true));
  }
  // A path with a byte that is not UTF-8, and one cut inside a character.
  std::string r = get(hub.port, "/\xff");
  EXPECT_EQ(status_code(r), 404) << r;
  EXPECT_FALSE(json::parse(body_of(r)).value("ok", true));
  r = http(hub.port, "POST /" + std::string(126, 'a') + e_acute +
                         " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 0\r\n\r\n");
  EXPECT_EQ(status_code(r), 404) << r;
  const json j404 = json::parse(body_of(r), nullptr, false);
  EXPECT_FALSE(j404.is_discarded()) << r;
  expect_serving(hub);
}

// The static-file route serves regular files under the web folder only.
TEST(SecurityHub, StaticFilesStayInsideTheWebFolder) {
  HubProcess hub("static", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  const fs::path web = hub.dir / "web";
  ASSERT_EQ(::mkfifo((web / "fifo").c_str(), 0644), 0);
  fs::create_symlink("/dev/zero", web / "zero");
  fs::create_symlink(hub.dir / "token.txt", web / "token.txt");
  fs::create_symlink("/etc", web / "etc");

  std::string r = get(hub.port, "/");
  EXPECT_EQ(status_code(r), 200);
  EXPECT_NE(r.find("Content-Security-Policy: default-src 'self'"), std::string::npos) << r;
  EXPECT_NE(r.find("frame-ancestors 'none'"), std::string::npos);
  EXPECT_NE(r.find("X-Frame-Options: DENY"), std::string::npos);

  for (const std::string target :
       {"//etc/passwd", "x/etc/passwd", "/etc/passwd", "//dev/zero", "/zero", "/fifo", "/token.txt",
        "/../token.txt", "/etc/passwd", "/%2e%2e/token.txt"}) {
    const auto t0 = std::chrono::steady_clock::now();
    r = get(hub.port, target);
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s) << target;  // no FIFO wait
    EXPECT_NE(status_code(r), 200) << target << ": " << r.substr(0, 200);
    EXPECT_EQ(r.find("root:"), std::string::npos) << target;
    EXPECT_EQ(r.find(kToken), std::string::npos) << target;
    EXPECT_LT(r.size(), 4096u) << target;
  }
  // A file above the size cap is refused too (the cap is 32 MiB).
  {
    std::ofstream big(web / "big.bin", std::ios::binary);
    big.seekp((33ll << 20) - 1);
    big.put('x');
  }
  r = get(hub.port, "/big.bin");
  EXPECT_EQ(status_code(r), 404);
  expect_serving(hub);
}

// Requests without reading the replies: the hub stops reading that client
// rather than queueing its replies without bound.
TEST(SecurityHub, AClientThatNeverReadsCannotGrowTheHubsMemory) {
  HubProcess hub("noread", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  std::this_thread::sleep_for(500ms);
  const long before = hub.rss_kb();
  const int fd = connect_to(hub.port);
  int small = 4096;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  int sndbuf = 64 << 10;
  ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof sndbuf);
  ::fcntl(fd, F_SETFL, O_NONBLOCK);
  std::string batch = hello();
  const std::string req =
      proto::encode_message(proto::MsgType::kRequest, R"({"id":1,"op":"status"})");
  std::string many;
  while (many.size() < (64u << 10)) many += req;
  send_all(fd, batch);
  // Offer 32 MB of status requests (each reply is about 40 times its
  // request); the hub stops taking them once 1 MiB of replies wait.
  std::size_t sent = 0;
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (sent < (32u << 20) && std::chrono::steady_clock::now() < until) {
    const ssize_t n = ::send(fd, many.data(), many.size(), MSG_NOSIGNAL);
    if (n > 0)
      sent += static_cast<std::size_t>(n);
    else
      std::this_thread::sleep_for(5ms);
  }
  std::this_thread::sleep_for(500ms);
  const long after = hub.rss_kb();
  EXPECT_LT(sent, 32u << 20) << "the hub kept reading a client that never reads";
  EXPECT_LT(after - before, 32 * 1024) << "hub memory grew by " << (after - before) << " kB";
  ::close(fd);
  expect_serving(hub);
}

// Idle connections after the hello are closed; connections of every kind
// count against one cap, and a freed place serves the next client.
TEST(SecurityHub, IdleConnectionsTimeOutAndEveryConnectionCounts) {
  HubProcess hub("idle", {"--idle-timeout", "1", "--max-connections", "40"});
  ASSERT_NE(hub.port, 0) << hub.err();
  std::vector<int> fds;
  for (int i = 0; i < 20; ++i) {
    const int fd = connect_to(hub.port);
    send_all(fd, hello());
    fds.push_back(fd);
  }
  for (int i = 0; i < 20; ++i) {  // SSE streams and idle HTTP count too
    const int fd = connect_to(hub.port);
    send_all(fd, i % 2 ? "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n" : "GET ");
    fds.push_back(fd);
  }
  std::this_thread::sleep_for(200ms);
  // The 41st is closed at once, unread.
  const int extra = connect_to(hub.port);
  send_all(extra, hello());
  EXPECT_TRUE(closed_by_peer(extra, 2s));
  ::close(extra);
  // The protocol connections that said hello and nothing else go after 1 s.
  for (int i = 0; i < 20; ++i) EXPECT_TRUE(closed_by_peer(fds[i], 3s)) << i;
  for (int fd : fds) ::close(fd);
  std::this_thread::sleep_for(200ms);
  const json st = json::parse(body_of(get(hub.port, "/api/status")));
  EXPECT_GE(st["server"]["connections_refused"].get<int>(), 1) << st.dump();
  expect_serving(hub);
}

// With its file descriptors used up the hub backs off instead of spinning,
// and serves again once they are free.
TEST(SecurityHub, RunningOutOfFileDescriptorsDoesNotSpin) {
  HubProcess hub("emfile", {"--max-connections", "1000"}, 64);
  ASSERT_NE(hub.port, 0) << hub.err();
  std::vector<int> fds;
  for (int i = 0; i < 100; ++i) {
    const int fd = connect_to(hub.port);
    if (fd >= 0) fds.push_back(fd);
  }
  std::this_thread::sleep_for(300ms);
  const double c0 = hub.cpu_s();
  std::this_thread::sleep_for(2s);
  const double used = hub.cpu_s() - c0;
  EXPECT_LT(used, 0.8) << "the hub used " << used << " s of CPU in 2 s while out of descriptors";
  for (int fd : fds) ::close(fd);
  // Served again once the descriptors are back: the accept back-off is at
  // most 1 s; an instrumented build needs longer to close 64 sessions.
  std::string status;
  for (int i = 0; i < 20 && status.empty(); ++i) {
    std::this_thread::sleep_for(500ms);
    status = body_of(get(hub.port, "/api/status"));
  }
  ASSERT_FALSE(status.empty()) << "the hub did not serve within 10 s of the descriptors' return";
  const json st = json::parse(status);
  EXPECT_GE(st["server"]["accept_errors"].get<int>(), 1) << st.dump();
  expect_serving(hub);
}

// A web page elsewhere (or one that re-binds its DNS name to 127.0.0.1)
// gets nothing from the Web API.
TEST(SecurityHub, BrowserPagesElsewhereGetNothing) {
  HubProcess hub("browser", {"--allow-host", "hub.lab"});
  ASSERT_NE(hub.port, 0) << hub.err();
  const std::string auth = "Authorization: Bearer " + kToken + "\r\n";
  // DNS rebinding: the page's own name in Host.
  std::string r = http(hub.port, "GET /api/status HTTP/1.1\r\nHost: evil.example:7878\r\n\r\n");
  EXPECT_EQ(status_code(r), 421) << r;
  EXPECT_EQ(r.find("\"running\""), std::string::npos);
  r = http(hub.port, "GET /api/stream HTTP/1.1\r\nHost: evil.example\r\n\r\n", 500);
  EXPECT_EQ(r.find("data:"), std::string::npos);
  r = http(hub.port, "GET /api/status HTTP/1.1\r\n\r\n");  // no Host at all
  EXPECT_NE(status_code(r), 200);
  EXPECT_EQ(status_code(get(hub.port, "/api/status")), 200);
  r = http(hub.port, "GET /api/status HTTP/1.1\r\nHost: hub.lab:1\r\n\r\n");
  EXPECT_EQ(status_code(r), 200) << "a name given with --allow-host is served";
  // Another origin, even with the token.
  r = http(hub.port,
           "POST /api/stop HTTP/1.1\r\nHost: 127.0.0.1\r\nOrigin: http://evil.example\r\n" + auth +
               "Content-Length: 0\r\n\r\n");
  EXPECT_EQ(status_code(r), 403) << r;
  r = get(hub.port, "/api/status", "Origin: http://evil.example\r\n");
  EXPECT_EQ(status_code(r), 403) << r;
  // The stream sends no CORS header.
  r = http(hub.port, "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 500);
  EXPECT_NE(r.find("data:"), std::string::npos);
  EXPECT_EQ(r.find("Access-Control-Allow-Origin"), std::string::npos);
  // A cross-site form can post text/plain with the token in it: refused.
  const std::string body = R"({"file":"csrf.csv","token":")" + kToken + R"("})";
  r = http(hub.port,
           "POST /api/record/start HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: text/plain\r\n"
           "Content-Length: " +
               std::to_string(body.size()) + "\r\n\r\n" + body);
  EXPECT_EQ(status_code(r), 415) << r;
  r = http(hub.port,
           "POST /api/record/start HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
           "application/json\r\nContent-Length: " +
               std::to_string(body.size()) + "\r\n\r\n" + body);
  EXPECT_EQ(status_code(r), 400) << r;
  // Nor in the query string.
  r = http(hub.port, "POST /api/record/start?token=" + kToken +
                         " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 0\r\n\r\n");
  EXPECT_EQ(status_code(r), 401) << r;
  EXPECT_FALSE(fs::exists(hub.dir / "rec" / "csrf.csv"));
  // The same origin with the token in the header works.
  r = http(hub.port, "POST /api/stop HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(hub.port) +
                         "\r\nOrigin: http://127.0.0.1:" + std::to_string(hub.port) + "\r\n" +
                         auth + "Content-Length: 0\r\n\r\n");
  EXPECT_EQ(status_code(r), 200) << r;
  // A wrong token is answered late.
  const auto t0 = std::chrono::steady_clock::now();
  r = http(hub.port,
           "POST /api/start HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer "
           "0000000000000000\r\nContent-Length: 0\r\n\r\n");
  EXPECT_EQ(status_code(r), 401);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 200ms);
  expect_serving(hub);
}

namespace {

/// One control request on a protocol connection that said hello; its reply
/// (null when none came within 5 s). Other messages are skipped.
json request(int fd, std::string& in, int id, const std::string& op, json body = json::object()) {
  body["id"] = id;
  body["op"] = op;
  send_all(fd, proto::encode_message(proto::MsgType::kRequest, body.dump()));
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (std::chrono::steady_clock::now() < until) {
    in += read_some(fd, 50ms);
    std::string_view rest = in;
    for (;;) {
      const auto r = proto::decode_message(rest, proto::kMaxHubMessage);
      if (r.status != proto::DecodeResult::Status::kMessage) break;
      rest.remove_prefix(r.consumed);
      if (r.message.type != proto::MsgType::kReply) continue;
      const json j = json::parse(r.message.payload);
      if (j.value("id", 0) == id) {
        in.erase(0, in.size() - rest.size());
        return j;
      }
    }
    in.erase(0, in.size() - rest.size());
  }
  return json();
}

}  // namespace

// record_start: no control characters, never over an existing file, never
// through a symlink.
TEST(SecurityHub, RecordStartNeverOverwritesOrFollowsLinks) {
  HubProcess hub("record", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  const fs::path rec = hub.dir / "rec";
  { std::ofstream(rec / "keep.csv") << "precious\n"; }
  { std::ofstream(hub.dir / "outside.txt") << "outside\n"; }
  fs::create_symlink(hub.dir / "outside.txt", rec / "link.csv");
  fs::create_symlink(hub.dir / "dangling.txt", rec / "dangling.csv");
  const int fd = connect_with_token(hub.port);
  ASSERT_GE(fd, 0);
  int id = 10;
  std::string in;
  const auto ask = [&](const std::string& file_json) {
    return request(fd, in, ++id, "record_start", {{"file", json::parse(file_json)}});
  };

  for (const std::string f : {R"("keep.csv\u0000.csv")", R"("a\nb.csv")", R"("keep.csv")",
                              R"("link.csv")", R"("dangling.csv")", R"("\u001b[2J.csv")"}) {
    const json r = ask(f);
    EXPECT_FALSE(r.value("ok", true)) << f << ": " << r.dump();
  }
  EXPECT_EQ(read_file(rec / "keep.csv"), "precious\n");
  EXPECT_EQ(read_file(hub.dir / "outside.txt"), "outside\n");
  EXPECT_FALSE(fs::exists(hub.dir / "dangling.txt"));
  const json ok = ask(R"("fresh.csv")");
  EXPECT_TRUE(ok.value("ok", false)) << ok.dump();
  ::close(fd);
  expect_serving(hub);
}

// SIGHUP (a closed terminal) stops the hub like SIGTERM: the recording is
// flushed and closed, the exit is clean.
TEST(SecurityHub, SighupFlushesAndClosesTheRecording) {
  for (const int sig : {SIGHUP, SIGINT, SIGTERM}) {
    const fs::path dir = temp_dir("sig" + std::to_string(sig));
    const fs::path file = dir / "run.csv";
    HubProcess h("sig_hub" + std::to_string(sig), {"--record", file.string()});
    ASSERT_NE(h.port, 0) << h.err();
    std::this_thread::sleep_for(1500ms);
    kill(h.pid, sig);
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(h.wait_exit(5s), 0) << "signal " << sig << ": " << h.err();
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
    const std::string csv = read_file(file);
    EXPECT_GT(csv.size(), 10000u) << "signal " << sig;
    EXPECT_EQ(csv.back(), '\n') << "the last row is whole";
    fs::remove_all(dir);
  }
}

// A weak token file is refused at start.
TEST(SecurityHub, AWeakTokenFileIsRefused) {
  const fs::path dir = temp_dir("weak");
  { std::ofstream(dir / "weak.txt") << "aaaaaaaaaaaaaaaa\n"; }
  HubProcess hub("weak_hub", {"--token-file", (dir / "weak.txt").string()}, 0, false);
  EXPECT_NE(hub.wait_exit(20s), 0);
  EXPECT_NE(hub.err().find("too easy to guess"), std::string::npos) << hub.err();
  fs::remove_all(dir);
}

// Numbers in queries and unknown configuration keys are refused by name.
TEST(SecurityHub, BadQueryNumbersAndUnknownConfigKeysAreRefused) {
  HubProcess hub("query", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  for (const std::string hz : {"nan", "inf", "-1", "0", "500", "abc", "1e999", "", "25x"}) {
    const std::string r =
        http(hub.port, "GET /api/stream?hz=" + hz + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 500);
    EXPECT_EQ(status_code(r), 400) << hz << ": " << r.substr(0, 200);
  }
  std::string r = http(hub.port, "GET /api/stream?hz=50 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 500);
  EXPECT_NE(r.find("data:"), std::string::npos);
  const std::string body = R"({"rte":100})";
  r = http(hub.port, "PUT /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " +
                         kToken + "\r\nContent-Type: application/json\r\nContent-Length: " +
                         std::to_string(body.size()) + "\r\n\r\n" + body);
  EXPECT_EQ(status_code(r), 400) << r;
  EXPECT_NE(r.find("'rte'"), std::string::npos) << r;
  expect_serving(hub);
}

// Plugins run in processes of their own: one that segfaults and one that
// hangs in on_frame, loaded while the hub records, are counted and started
// again; the recording loses no frame, clients are still served, and SIGTERM
// still stops the hub within 2 s.
TEST(SecurityHub, CrashingAndHangingPluginsCostNoFrameAndNoShutdown) {
  const fs::path dir = temp_dir("plugins_rec");
  const fs::path file = dir / "run.csv";
  HubProcess hub("plugins", {"--record", file.string(), "--plugin-dir", MIMU_TEST_PLUGIN_DIR});
  ASSERT_NE(hub.port, 0) << hub.err();
  const int fd = connect_with_token(hub.port);
  ASSERT_GE(fd, 0);
  std::string in;
  int id = 0;
  const json crash =
      request(fd, in, ++id, "plugin_load", {{"name", "crashing"}, {"config", {{"crash_at", 20}}}});
  ASSERT_TRUE(crash.value("ok", false)) << crash.dump() << hub.err();
  const json hang =
      request(fd, in, ++id, "plugin_load", {{"name", "hanging"}, {"config", {{"hang_at", 30}}}});
  ASSERT_TRUE(hang.value("ok", false)) << hang.dump() << hub.err();
  // Wait until the crashing plugin has crashed twice and the hanging one
  // has been killed by the watchdog once (100 frames/s: 0.2 s and 0.3 s in,
  // then after each restart's back-off).
  std::uint64_t crashes = 0, hangs = 0, restarts = 0;
  const auto until = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < until && (crashes < 2 || hangs < 1)) {
    std::this_thread::sleep_for(200ms);
    const json s = request(fd, in, ++id, "status");
    ASSERT_TRUE(s.is_object()) << "no status reply: " << hub.err();
    crashes = hangs = restarts = 0;
    for (const auto& p : s.value("plugins", json::array())) {
      crashes += p.value("crashes", 0u);
      hangs += p.value("hangs", 0u);
      restarts += p.value("restarts", 0u);
    }
  }
  EXPECT_GE(crashes, 2u) << hub.err();
  EXPECT_GE(hangs, 1u) << hub.err();
  EXPECT_GE(restarts, 2u);
  ::close(fd);
  expect_serving(hub);
  const std::string log = hub.err();
  EXPECT_NE(log.find("crashed"), std::string::npos) << log;
  EXPECT_NE(log.find("hung"), std::string::npos) << log;

  // A hung plugin may be in on_frame right now: SIGTERM stops the hub anyway.
  kill(hub.pid, SIGTERM);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(hub.wait_exit(5s), 0) << hub.err();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);

  // Every tick from the first recorded to the last, each with both nodes.
  std::ifstream csv(file);
  std::string line;
  std::getline(csv, line);  // the header
  std::map<std::uint64_t, int> rows;
  while (std::getline(csv, line))
    if (!line.empty()) ++rows[std::stoull(line.substr(0, line.find(',')))];
  ASSERT_GT(rows.size(), 100u);
  const std::uint64_t first = rows.begin()->first, last = rows.rbegin()->first;
  EXPECT_EQ(rows.size(), last - first + 1) << "frames lost in the recording";
  for (const auto& [tick, n] : rows) EXPECT_EQ(n, 2) << "tick " << tick;
  fs::remove_all(dir);
}

// A wrong token in the binary protocol's hello is answered late, as over
// HTTP, and counted; the right one is answered at once.
TEST(SecurityHub, WrongTokensInTheProtocolAreThrottled) {
  HubProcess hub("proto_token", {});
  ASSERT_NE(hub.port, 0) << hub.err();
  for (int attempt = 0; attempt < 3; ++attempt) {
    const int fd = connect_to(hub.port);
    ASSERT_GE(fd, 0);
    const auto t0 = std::chrono::steady_clock::now();
    send_all(fd, hello("00000000000000000000000000000000"));
    const auto msgs = messages(read_some(fd, 3s, 5));
    const auto waited = std::chrono::steady_clock::now() - t0;
    ::close(fd);
    ASSERT_EQ(msgs.size(), 1u);
    EXPECT_EQ(msgs[0].type, proto::MsgType::kError);
    EXPECT_NE(msgs[0].payload.find("wrong token"), std::string::npos) << msgs[0].payload;
    EXPECT_GE(waited, 240ms);
  }
  const int fd = connect_to(hub.port);
  const auto t0 = std::chrono::steady_clock::now();
  send_all(fd, hello(kToken));
  std::string in = read_some(fd, 3s, 5);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 200ms);
  const json s = request(fd, in, 1, "status");
  ::close(fd);
  EXPECT_EQ(s.value("server", json::object()).value("wrong_tokens", 0u), 3u) << s.dump();
  expect_serving(hub);
}

// A client with the token cannot load plugins without end (each instance
// runs every frame in a process of its own): past --max-plugins the load is
// refused with the limit named, and a freed place serves the next load.
TEST(SecurityHub, PluginLoadsStopAtTheLimit) {
  HubProcess hub("plugin_cap", {"--max-plugins", "2"});
  ASSERT_NE(hub.port, 0) << hub.err();
  const int fd = connect_with_token(hub.port);
  ASSERT_GE(fd, 0);
  std::string in;
  int id = 0;
  std::vector<std::string> ids;
  for (int k = 0; k < 2; ++k) {
    const json r = request(fd, in, ++id, "plugin_load", {{"name", "tremor"}});
    ASSERT_TRUE(r.value("ok", false)) << r.dump() << hub.err();
    ids.push_back(r["plugin"]["id"].get<std::string>());
  }
  const json refused = request(fd, in, ++id, "plugin_load", {{"name", "tremor"}});
  EXPECT_FALSE(refused.value("ok", true)) << refused.dump();
  EXPECT_NE(refused.dump().find("--max-plugins"), std::string::npos) << refused.dump();
  EXPECT_EQ(request(fd, in, ++id, "plugin_list")["plugins"].size(), 2u);
  ASSERT_TRUE(request(fd, in, ++id, "plugin_unload", {{"plugin", ids[0]}}).value("ok", false));
  const json again = request(fd, in, ++id, "plugin_load", {{"name", "tremor"}});
  EXPECT_TRUE(again.value("ok", false)) << again.dump() << hub.err();
  ::close(fd);
  expect_serving(hub);
}

}  // namespace security_hub_test
