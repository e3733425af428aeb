// Many hubs through a broker, as an operator runs them: `mimu hub --mqtt`
// and `mimu collect` as processes, both with a password file, TLS and
// client certificates, against a real mosquitto that is killed and started
// again mid-stream.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "helpers/mqtt_tls_files.hpp"
#include "mimu/net/mqtt_client.hpp"

namespace fs = std::filesystem;
using namespace std::chrono_literals;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The mimu CLI of this build as a child process, its stdout and stderr in
/// `log`.
pid_t spawn_cli(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setenv("ASAN_OPTIONS", "detect_leaks=0", 1);
    (void)std::freopen(log.c_str(), "w", stdout);
    ::dup2(::fileno(stdout), 2);
    std::vector<char*> argv{const_cast<char*>(MIMU_CLI_PATH)};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(MIMU_CLI_PATH, argv.data());
    ::_exit(127);
  }
  return pid;
}

bool wait_for_text(const fs::path& log, const std::string& text, std::chrono::seconds limit) {
  const auto until = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < until) {
    if (slurp(log).find(text) != std::string::npos) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

int wait_exit(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// A collect CSV: the ticks it holds (every node's row of a tick), and
/// whether its rows are in time order.
struct Merged {
  std::set<std::uint64_t> ticks;
  std::size_t rows = 0;
  bool in_time_order = true;
};

Merged read_merged(const fs::path& csv) {
  Merged m;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // time_ns,hub,tick,node,...
  long long last_t = -1;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string t, hub, tick;
    std::getline(ss, t, ',');
    std::getline(ss, hub, ',');
    std::getline(ss, tick, ',');
    const long long tn = std::stoll(t);
    if (tn < last_t) m.in_time_order = false;
    last_t = tn;
    m.ticks.insert(std::stoull(tick));
    ++m.rows;
  }
  return m;
}

}  // namespace

// The broker requires a password and client certificates on its TLS
// listener. `mimu hub` publishes 2 nodes at 100 Hz, keeping at most 20
// messages (2 s of frames) while the broker is away; one `mimu collect`
// merges until the broker is killed, a second one from its restart 4.5 s
// later. The hub resumes publishing; every tick it made is either in one of
// the merged files or counted lost in the hub's final line, exactly; each
// file is in time order.
TEST(MqttCli, HubAndCollectOverTlsAndAPasswordCountABrokerOutageExactly) {
  const mimu::test::SecureFiles f = mimu::test::make_secure_files();
  ASSERT_FALSE(f.dir.empty()) << "openssl or mosquitto_passwd failed";
  mimu::net::LocalBrokerSecurity sec;
  sec.password_file = f.passwd;
  sec.ca = f.ca;
  sec.cert = f.server_cert;
  sec.key = f.server_key;
  sec.require_certificate = true;
  mimu::net::LocalBroker broker("/usr/sbin/mosquitto", sec);
  const std::string where = "127.0.0.1:" + std::to_string(broker.address().port);
  const std::vector<std::string> login = {
      "--mqtt-user", "mimu",        "--mqtt-password-file", f.password_file, "--mqtt-ca",
      f.ca,          "--mqtt-cert", f.client_cert,          "--mqtt-key",    f.client_key};
  const auto collect = [&](const fs::path& csv, const fs::path& log) {
    std::vector<std::string> a = {"collect", "--broker",   where,           "--hub", "cli",
                                  "-o",      csv.string(), "--max-wait-ms", "300"};
    a.insert(a.end(), login.begin(), login.end());
    return spawn_cli(a, log);
  };

  // A wrong password is refused, naming the broker.
  {
    const fs::path bad = f.dir / "bad.txt";
    { std::ofstream(bad) << "wrong\n"; }
    std::vector<std::string> a = {"collect", "--broker", where, "--duration", "1"};
    for (std::size_t i = 0; i < login.size(); ++i)
      a.push_back(login[i] == f.password_file ? bad.string() : login[i]);
    const fs::path log = f.dir / "bad.log";
    EXPECT_NE(wait_exit(spawn_cli(a, log)), 0);
    EXPECT_NE(slurp(log).find(where), std::string::npos) << slurp(log);
  }

  const fs::path csv1 = f.dir / "before.csv", csv2 = f.dir / "after.csv";
  const fs::path log1 = f.dir / "collect1.log", log2 = f.dir / "collect2.log";
  const fs::path hub_log = f.dir / "hub.log";
  const pid_t c1 = collect(csv1, log1);
  ASSERT_TRUE(wait_for_text(log1, "collect: subscribed", 30s)) << slurp(log1);
  std::vector<std::string> h = {"hub", "--port",     "0",   "--nodes",      "2",   "--rate",
                                "100", "--hub-id",   "cli", "--mqtt",       where, "--mqtt-backlog",
                                "20",  "--duration", "18",  "--body-model", "none"};
  h.insert(h.end(), login.begin(), login.end());
  const pid_t hub = spawn_cli(h, hub_log);
  ASSERT_TRUE(wait_for_text(hub_log, "publishing to mqtt://", 30s)) << slurp(hub_log);
  std::this_thread::sleep_for(3s);
  broker.kill_now();
  ::kill(c1, SIGINT);
  EXPECT_EQ(wait_exit(c1), 0) << slurp(log1);
  // Away for 4.5 s: the hub's reconnects (1 s, doubling) reach the broker
  // only after the second collector has subscribed.
  std::this_thread::sleep_for(4500ms);
  broker.restart();
  const pid_t c2 = collect(csv2, log2);
  EXPECT_TRUE(wait_for_text(log2, "collect: subscribed", 30s)) << slurp(log2);
  EXPECT_EQ(wait_exit(hub), 0) << slurp(hub_log);
  std::this_thread::sleep_for(2s);  // the last batches reach the collector
  ::kill(c2, SIGINT);
  EXPECT_EQ(wait_exit(c2), 0) << slurp(log2);

  const std::string out = slurp(hub_log);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(
      out, m,
      std::regex(R"(published ([0-9]+) frames to the broker \(([0-9]+) dropped in the hub's )"
                 R"(queue, ([0-9]+) lost while the broker was away\))")))
      << out;
  const std::uint64_t published = std::stoull(m[1].str()), dropped = std::stoull(m[2].str()),
                      lost = std::stoull(m[3].str());
  ASSERT_TRUE(std::regex_search(out, m, std::regex(R"(stopped after ([0-9]+) ticks)"))) << out;
  const std::uint64_t ticks = std::stoull(m[1].str());
  const Merged a = read_merged(csv1), b = read_merged(csv2);
  EXPECT_TRUE(a.in_time_order);
  EXPECT_TRUE(b.in_time_order);
  EXPECT_EQ(a.rows, 2 * a.ticks.size());
  EXPECT_EQ(b.rows, 2 * b.ticks.size());
  std::set<std::uint64_t> all = a.ticks;
  all.insert(b.ticks.begin(), b.ticks.end());
  // 7.5 s of the outage's frames against a 2 s backlog: frames are lost,
  // and the hub resumes with the newest of them.
  EXPECT_GT(lost, 300u) << out;
  EXPECT_GT(b.ticks.size(), 400u) << "the hub did not publish again after the outage";
  ASSERT_FALSE(b.ticks.empty());
  EXPECT_GT(*b.ticks.begin(), *a.ticks.rbegin());
  EXPECT_EQ(published, ticks - dropped - lost) << out;
  EXPECT_EQ(all.size(), published) << "every published frame merged once";
  EXPECT_EQ(ticks - all.size(), lost + dropped) << "the ticks missing are the ones counted lost";
  fs::remove_all(f.dir);
}
