// The mixed attack: a real `mimu hub` with 7 nodes and 4 honest protocol
// clients, while 200 connections that said hello sit idle, 200 SSE streams
// are open, one client subscribes and never reads, and a flood of malformed
// requests (binary protocol and HTTP) arrives. The honest clients must lose
// no frame, their sample-to-client latency must stay within a bound and the
// hub's memory within a stated bound of its idle figure.
//
// A Release build runs the target itself: 7 nodes x 1 kHz, latency p99 at
// most 1 ms. A sanitizer build is 5 to 15 times slower per instruction, so
// it runs the same attack at 7 nodes x 200 Hz with a 25 ms p99 bound.
//
// The second test runs it all at SCHED_FIFO priority 50 (hub and honest
// clients), as `mimu hub --realtime 50`.
//
// A measurement, not part of the suite (DISABLED_): on the shared 2-core
// machine at a load average of 8 even the ASan build at 200 Hz starves (the
// hub's I/O thread gets a fraction of a core). Run it on a quiet machine:
//   cmake -S . -B build-rel -G Ninja -DCMAKE_BUILD_TYPE=Release
//   cmake --build build-rel -j1 --target mimu_cli security_tests
//   ./build-rel/tests/security_tests --gtest_filter='SecurityLoad.*'
//   --gtest_also_run_disabled_tests
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <sstream>
#include <thread>
#include <vector>

#include "helpers/raw_socket.hpp"
#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/server/hub_client.hpp"
#include "mimu/hub/server/protocol.hpp"

namespace security_load_test {

namespace fs = std::filesystem;
namespace hub = mimu::hub;
namespace proto = mimu::hub::proto;
using namespace std::chrono_literals;

namespace {

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr int kRateHz = 200;
constexpr double kP99BoundUs = 25000;
#else
constexpr int kRateHz = 1000;
constexpr double kP99BoundUs = 1000;
#endif

const std::string kToken = "0f3c9a7e21b84d6f9e0a5c3b7d1f2e48";

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

long rss_kb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

using mimu::test::connect_to;
using mimu::test::send_all;

std::string hello_msg() {
  return proto::encode_message(proto::MsgType::kHello,
                               R"({"protocol":"mimu-hub","version":1,"client":"idle"})");
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

struct Tally {
  std::vector<double> latency_us;
  std::uint64_t messages = 0, gaps = 0, dropped = 0, last_tick = 0;
  bool any = false;
};

// The attack against a hub whose acquisition, pipeline and I/O threads run
// at SCHED_FIFO `realtime` (0: normal scheduling), as do the honest clients'
// threads (on a network they would be on another machine, not sharing the
// attacker's cores).
void run_mixed_attack(int realtime) {
  // Room for the attack's 400-odd connections on both sides.
  rlimit rl{};
  getrlimit(RLIMIT_NOFILE, &rl);
  rl.rlim_cur = std::min<rlim_t>(rl.rlim_max, 4096);
  setrlimit(RLIMIT_NOFILE, &rl);
  ASSERT_GE(rl.rlim_cur, 1024u) << "the descriptor limit is too low for this test";

  const fs::path dir = fs::temp_directory_path() / ("mimu_load_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  { std::ofstream(dir / "token.txt") << kToken << "\n"; }
  const fs::path out = dir / "hub.out", err = dir / "hub.err";
  const pid_t pid = fork();
  if (pid == 0) {
    ::setenv("ASAN_OPTIONS", "quarantine_size_mb=0:detect_leaks=0", 1);
    (void)std::freopen(out.c_str(), "w", stdout);
    (void)std::freopen(err.c_str(), "w", stderr);
    const std::string tf = (dir / "token.txt").string();
    const std::string rate = std::to_string(kRateHz);
    const std::string priority = std::to_string(realtime);
    execl(MIMU_CLI_PATH, MIMU_CLI_PATH, "hub", "--port", "0", "--nodes", "7", "--rate",
          rate.c_str(), "--sim-loop", "3", "--max-connections", "1024", "--token-file", tf.c_str(),
          "--realtime", priority.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  std::uint16_t port = 0;
  const std::regex re("listening on 127\\.0\\.0\\.1:([0-9]+)");
  for (int i = 0; i < 3000 && port == 0; ++i) {
    std::smatch m;
    const std::string s = read_file(out);
    if (std::regex_search(s, m, re)) port = static_cast<std::uint16_t>(std::stoi(m[1].str()));
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_NE(port, 0) << read_file(err);

  // Idle: the hub acquiring and filtering 7 nodes at 1 kHz, no client.
  std::this_thread::sleep_for(2s);
  std::vector<long> idle;
  for (int i = 0; i < 5; ++i) {
    idle.push_back(rss_kb(pid));
    std::this_thread::sleep_for(200ms);
  }
  std::sort(idle.begin(), idle.end());
  const long idle_kb = idle[2];

  std::atomic<bool> stop{false};
  std::vector<Tally> tallies(4);
  std::vector<std::thread> honest;
  std::atomic<int> ready{0};
  for (auto& t : tallies)
    honest.emplace_back([&, tp = &t] {
      if (!hub::make_thread_realtime(realtime)) std::printf("client: SCHED_FIFO refused\n");
      hub::ClientOptions co;
      co.port = port;
      hub::HubClient c(co);
      c.subscribe("orientation");
      ++ready;
      while (!stop) {
        auto m = c.next(100ms);
        if (!m || m->type != proto::MsgType::kData) continue;
        const std::int64_t now = hub::hub_now_ns();
        const auto d = proto::decode_data(m->payload);
        if (d.nodes.empty()) continue;
        tp->latency_us.push_back(static_cast<double>(now - d.nodes[0].receive_time_ns) * 1e-3);
        if (tp->any && d.tick != tp->last_tick + 1) tp->gaps += d.tick - tp->last_tick - 1;
        tp->any = true;
        tp->last_tick = d.tick;
        tp->dropped = d.dropped;
        ++tp->messages;
      }
    });
  while (ready < 4) std::this_thread::sleep_for(10ms);

  // 200 idle connections past their hello, 200 SSE streams, one that never reads.
  std::vector<int> idle_fds, sse_fds;
  for (int i = 0; i < 200; ++i) {
    const int fd = connect_to(port);
    ASSERT_GE(fd, 0);
    send_all(fd, hello_msg());
    idle_fds.push_back(fd);
  }
  for (int i = 0; i < 200; ++i) {
    const int fd = connect_to(port);
    ASSERT_GE(fd, 0);
    send_all(fd, "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    sse_fds.push_back(fd);
  }
  const int deaf = connect_to(port);
  send_all(deaf, hello_msg());
  send_all(deaf, proto::encode_message(proto::MsgType::kRequest,
                                       R"({"id":1,"op":"subscribe","stream":"raw"})"));
  // The readers of the idle and SSE connections (an idle client still
  // reads its hello reply; an SSE client reads its events).
  std::uint64_t sse_bytes = 0;
  std::thread readers([&] {
    std::vector<pollfd> p;
    for (int fd : idle_fds) p.push_back({fd, POLLIN, 0});
    for (int fd : sse_fds) p.push_back({fd, POLLIN, 0});
    char buf[16384];
    while (!stop) {
      if (::poll(p.data(), p.size(), 50) <= 0) continue;
      for (std::size_t i = 0; i < p.size(); ++i)
        if (p[i].revents != 0) {
          const ssize_t n = ::recv(p[i].fd, buf, sizeof buf, MSG_DONTWAIT);
          if (n > 0 && i >= idle_fds.size()) sse_bytes += static_cast<std::uint64_t>(n);
          if (n == 0) p[i].events = 0;
        }
    }
  });
  // The flood: malformed requests of both kinds, one connection each.
  std::atomic<std::uint64_t> flood{0};
  std::thread flooder([&] {
    std::mt19937 rng(7);
    const std::vector<std::string> bad = {
        std::string("\x10\x00\x00\x00\x09garbage!", 9) + std::string(16, '\xff'),
        proto::encode_message(proto::MsgType::kHello, "{not json"),
        hello_msg() + proto::encode_message(proto::MsgType::kRequest, R"({"id":"x","op":7})"),
        "GET /\xff\xfe HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
        "POST /api/record/start HTTP/1.1\r\nHost: evil.example\r\nContent-Length: 2\r\n\r\n{}",
        "GET //etc/passwd HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
        "PUT /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 999999\r\n\r\nxx",
        "BREW /pot HTTP/1.1\r\n\r\n"};
    while (!stop) {
      const int fd = connect_to(port);
      if (fd < 0) continue;
      std::string s = bad[rng() % bad.size()];
      if (rng() % 4 == 0) s[rng() % s.size()] = static_cast<char>(rng());
      send_all(fd, s);
      ::shutdown(fd, SHUT_WR);
      char buf[4096];
      pollfd p{fd, POLLIN, 0};
      while (::poll(&p, 1, 200) > 0 && ::recv(fd, buf, sizeof buf, 0) > 0) {
      }
      ::close(fd);
      ++flood;
    }
  });

  // 10 s under attack; the hub's memory sampled every 250 ms.
  std::vector<long> under;
  for (int i = 0; i < 40; ++i) {
    std::this_thread::sleep_for(250ms);
    under.push_back(rss_kb(pid));
  }
  const long peak_kb = *std::max_element(under.begin(), under.end());
  stop = true;
  flooder.join();
  readers.join();
  for (auto& th : honest) th.join();
  for (int fd : idle_fds) ::close(fd);
  for (int fd : sse_fds) ::close(fd);
  ::close(deaf);
  const bool alive = waitpid(pid, nullptr, WNOHANG) == 0;
  kill(pid, SIGTERM);
  waitpid(pid, nullptr, 0);
  ASSERT_TRUE(alive) << read_file(err);

  std::vector<double> p50s, p99s;
  std::uint64_t lost = 0, messages = 0;
  for (const auto& t : tallies) {
    lost += t.gaps + t.dropped;
    messages += t.messages;
    p50s.push_back(percentile(t.latency_us, 0.50));
    p99s.push_back(percentile(t.latency_us, 0.99));
  }
  double loadavg[3] = {-1, -1, -1};
  (void)getloadavg(loadavg, 3);
  std::printf(
      "mixed attack, 10 s, 7 nodes x %d Hz, SCHED_FIFO %d (0: off): %llu frames to 4 honest "
      "clients, %llu lost; "
      "latency p50 %.0f us, p99 %.0f us (medians over the clients); %llu malformed "
      "connections (%.0f/s), %llu SSE bytes; hub RSS idle %ld kB, peak under attack %ld kB "
      "(+%ld kB); load average %.2f %.2f %.2f\n",
      kRateHz, realtime, static_cast<unsigned long long>(messages),
      static_cast<unsigned long long>(lost), percentile(p50s, 0.5), percentile(p99s, 0.5),
      static_cast<unsigned long long>(flood.load()), static_cast<double>(flood.load()) / 10.0,
      static_cast<unsigned long long>(sse_bytes), idle_kb, peak_kb, peak_kb - idle_kb, loadavg[0],
      loadavg[1], loadavg[2]);
  EXPECT_EQ(lost, 0u) << "honest clients lost frames";
  // Every client gets at least 80 % of the 10 s of frames (the rest is the
  // time their subscription and the attack take to start and stop).
  EXPECT_GT(messages, static_cast<std::uint64_t>(4 * kRateHz * 10 * 8 / 10))
      << "honest clients got too few frames";
  EXPECT_LE(percentile(p99s, 0.5), kP99BoundUs) << "honest clients' latency grew under attack";
  EXPECT_GT(sse_bytes, 0u);
  EXPECT_GT(flood.load(), 100u);
  // The bound: 400 connections' buffers (SSE queue 64 frames, replies 1 MiB
  // cap only for readers that stop), the deaf client's 256 frames; 64 MiB
  // above idle leaves room for the allocator and stays far from unbounded.
  EXPECT_LT(peak_kb - idle_kb, 64L * 1024) << "hub memory grew under attack";
  fs::remove_all(dir);
}

}  // namespace

TEST(SecurityLoad, DISABLED_AMixedAttackCostsTheHonestClientsNoFrameAndLittleLatency) {
  run_mixed_attack(0);
}

// The same at `mimu hub --realtime 50`, how a capture session is meant to be
// run where the system allows it (docs/hub.md): the attacker's processes and
// the hub's connections to them no longer delay the frames' threads.
TEST(SecurityLoad, DISABLED_AtRealtimePriorityAMixedAttackCostsTheHonestClientsNoFrame) {
  run_mixed_attack(50);
}

}  // namespace security_load_test
