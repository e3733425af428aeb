// Many hubs through a broker: the stream payload, the merge by
// time, and publishers and `mimu collect`'s collector through a real
// mosquitto started on loopback.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include <unistd.h>

#include "mimu/net/clock_sync.hpp"
#include "mimu/net/collector.hpp"
#include "mimu/net/mqtt_client.hpp"
#include "mimu/net/stream_payload.hpp"
#include "mimu/net/stream_publisher.hpp"
#include "mimu/net/time_merger.hpp"

namespace net_mqtt_test {

namespace {

using namespace mimu::net;
using namespace std::chrono_literals;

StreamFrame frame(std::uint64_t tick, std::int64_t time_ns, std::size_t nodes) {
  StreamFrame f;
  f.tick = tick;
  f.time_ns = time_ns;
  for (std::size_t i = 0; i < nodes; ++i) {
    StreamNode s;
    s.counter = static_cast<std::uint16_t>(tick * 3 + i);
    s.status = static_cast<std::uint8_t>(i % 4);
    s.flags = static_cast<std::uint32_t>(0x10 + i);
    s.device_time_ns = time_ns + static_cast<std::int64_t>(i) * 1000;
    s.quat = {0.5f, 0.5f, -0.5f, static_cast<float>(i) * 0.1f};
    f.nodes.push_back(s);
  }
  return f;
}

StreamBatch batch(std::uint32_t seq, std::uint64_t first_tick, std::size_t frames,
                  std::int64_t t0_ns, std::int64_t step_ns, std::size_t nodes = 7) {
  StreamBatch b;
  b.seq = seq;
  b.rate_hz = 1000.0f;
  for (std::size_t k = 0; k < frames; ++k)
    b.frames.push_back(
        frame(first_tick + k, t0_ns + static_cast<std::int64_t>(k) * step_ns, nodes));
  return b;
}

TEST(StreamPayload, RoundTripKeepsEveryField) {
  const StreamBatch b = batch(42, 1000, 10, 123456789, 1000000);
  const auto bytes = encode_batch(b);
  EXPECT_EQ(bytes.size(), kStreamHeaderSize + 10 * (kStreamFrameHeaderSize + 7 * kStreamNodeSize));
  EXPECT_EQ(decode_batch(bytes), b);
}

TEST(StreamPayload, MalformedMessagesAreRefusedWithTheReason) {
  auto bytes = encode_batch(batch(1, 0, 3, 0, 1000000, 2));
  auto expect_error = [](std::vector<std::uint8_t> b, const std::string& what) {
    try {
      decode_batch(b);
      ADD_FAILURE() << "accepted a message with " << what;
    } catch (const PayloadError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error({bytes.begin(), bytes.begin() + 10}, "shorter than");
  auto bad_magic = bytes;
  bad_magic[0] = 'X';
  expect_error(bad_magic, "magic");
  auto bad_version = bytes;
  bad_version[4] = 9;
  expect_error(bad_version, "version 9");
  auto truncated = bytes;
  truncated.pop_back();
  expect_error(truncated, "need");
  auto zero_frames = bytes;
  zero_frames[6] = zero_frames[7] = 0;
  expect_error(zero_frames, "frame count 0");
  // Every shorter prefix is refused, none crashes.
  for (std::size_t n = 0; n < bytes.size(); ++n)
    EXPECT_THROW(decode_batch({bytes.data(), n}), PayloadError) << n;
}

TEST(TimeMerger, InterleavesHubsByTimeAndCountsLosses) {
  TimeMerger m(200ms);
  const std::int64_t ms = 1000000;
  // Hub a at 0, 1, 2 ... ms; hub b half a millisecond later; b's batch with
  // ticks 10-19 is lost on the way.
  m.push("a", batch(0, 0, 10, 0, ms), 0);
  m.push("b", batch(0, 0, 10, ms / 2, ms), 0);
  m.push("a", batch(1, 10, 10, 10 * ms, ms), 1);
  m.push("b", batch(2, 20, 10, 20 * ms + ms / 2, ms), 1);
  m.push("a", batch(2, 20, 10, 20 * ms, ms), 2);
  std::vector<MergedFrame> out;
  m.drain(3, out);
  // Released: everything up to the older newest frame (a's 29 ms).
  ASSERT_FALSE(out.empty());
  for (std::size_t i = 1; i < out.size(); ++i)
    EXPECT_LE(out[i - 1].frame.time_ns, out[i].frame.time_ns);
  EXPECT_EQ(out.back().frame.time_ns, 29 * ms);
  EXPECT_EQ(out.size(), 30u + 20u - 1u);  // b's 29.5 ms frame waits for a
  const auto s = m.stats();
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].lost, 0u);
  EXPECT_EQ(s[1].lost, 10u);
  EXPECT_EQ(m.released_late(), 0u);
}

// Spoofed batches (a time of INT64_MAX, a tick far ahead that would count
// 10^19 lost frames, a time running backwards, a NaN rate) are refused and
// counted, and the hub's own stream goes on unharmed.
TEST(TimeMerger, RefusesAndCountsImplausibleBatches) {
  TimeMerger m(200ms);
  const std::int64_t ms = 1000000;
  m.push("a", batch(0, 0, 10, 0, ms), 0);
  StreamBatch bad_time = batch(1, 10, 1, 0, ms);
  bad_time.frames[0].time_ns = std::numeric_limits<std::int64_t>::max();
  m.push("a", bad_time, 1);
  m.push("a", batch(1, std::numeric_limits<std::uint64_t>::max() - 5, 1, 10 * ms, ms), 1);
  m.push("a", batch(1, 10, 1, -5000 * ms, ms), 1);
  StreamBatch bad_rate = batch(1, 10, 1, 10 * ms, ms);
  bad_rate.rate_hz = std::numeric_limits<float>::quiet_NaN();
  m.push("a", bad_rate, 1);
  m.push("a", batch(1, 10, 10, 10 * ms, ms), 2);
  std::vector<MergedFrame> out;
  m.drain_all(out);
  EXPECT_EQ(out.size(), 20u);
  const auto s = m.stats();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].refused, 4u);
  EXPECT_EQ(s[0].lost, 0u);
  EXPECT_EQ(s[0].last_tick, 19u);
  for (const auto& f : out) EXPECT_LT(f.frame.time_ns, 20 * ms);
}

TEST(TimeMerger, ASilentHubDelaysTheStreamByAtMostMaxWait) {
  TimeMerger m(std::chrono::nanoseconds(50));
  m.push("a", batch(0, 0, 5, 0, 10), 0);
  m.push("b", batch(0, 0, 5, 5, 10), 0);
  m.push("a", batch(1, 5, 5, 50, 10), 100);  // b has fallen silent
  std::vector<MergedFrame> out;
  m.drain(120, out);  // b is no longer live: a's frames are safe
  EXPECT_EQ(out.size(), 15u);
  m.push("a", batch(2, 10, 5, 100, 10), 130);
  out.clear();
  m.drain(140, out);
  EXPECT_EQ(out.size(), 5u);
}

TEST(MqttBroker, TwoHubsPublishThroughMosquittoAndTheCollectorLosesNothing) {
  LocalBroker broker;
  const auto csv = std::filesystem::temp_directory_path() / "mimu_collect_test.csv";
  CollectorOptions co;
  co.broker = broker.address();
  co.output_csv = csv.string();
  co.max_wait = 500ms;
  co.hubs = {"upper", "lower"};  // expected: the merge waits for both from the start
  Collector collector(co);

  const std::size_t frames = 3000, nodes = 7;
  auto run_hub = [&](const std::string& id, std::int64_t offset_ns) {
    PublisherOptions po;
    po.hub_id = id;
    po.broker = broker.address();
    for (std::size_t i = 0; i < nodes; ++i) po.node_names.push_back(fmt::format("node{}", i));
    StreamPublisher pub(po);
    for (std::size_t k = 0; k < frames; ++k) {
      pub.publish(frame(k, static_cast<std::int64_t>(k) * 1000000 + offset_ns, nodes), 1000.0f);
      if (k % 100 == 99) std::this_thread::sleep_for(1ms);  // paced like a 1 kHz chain
    }
    EXPECT_TRUE(pub.wait_acknowledged(10s)) << id;
    EXPECT_EQ(pub.messages_published(), frames / 10);
  };
  std::thread upper(run_hub, "upper", 0), lower(run_hub, "lower", 400000);
  upper.join();
  lower.join();
  // A message that is not a batch is counted, and the stream goes on.
  {
    MqttClient garbage("garbage", broker.address());
    const std::vector<std::uint8_t> junk{1, 2, 3};
    garbage.publish(orientation_topic("upper"), junk, 1);
    EXPECT_TRUE(garbage.wait_acknowledged(5s));
  }
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  for (;;) {
    const auto st = collector.status();
    std::uint64_t got = 0;
    for (const auto& h : st.hubs) got += h.frames;
    if ((got == 2 * frames && st.bad_messages == 1) || std::chrono::steady_clock::now() > deadline)
      break;
    std::this_thread::sleep_for(20ms);
  }
  collector.stop();
  const auto st = collector.status();
  ASSERT_EQ(st.hubs.size(), 2u);
  for (const auto& h : st.hubs) {
    EXPECT_EQ(h.frames, frames) << h.hub;
    EXPECT_EQ(h.lost, 0u) << h.hub;
    EXPECT_EQ(h.out_of_order, 0u) << h.hub;
    EXPECT_EQ(h.first_tick, 0u);
    EXPECT_EQ(h.last_tick, frames - 1);
  }
  EXPECT_EQ(st.bad_messages, 1u);
  EXPECT_NE(st.last_error.find("shorter than"), std::string::npos) << st.last_error;
  EXPECT_EQ(st.released_late, 0u);
  EXPECT_EQ(st.rows_written, 2 * frames * nodes);
  ASSERT_EQ(st.infos.size(), 2u);
  EXPECT_EQ(st.infos.at("lower").at("nodes").size(), nodes);

  // The recording is in time order, both hubs interleaved, every row there.
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "time_ns,hub,tick,node,counter,status,flags,device_time_ns,qw,qx,qy,qz");
  long long last_t = -1;
  std::size_t rows = 0, upper_rows = 0;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string t, hub;
    std::getline(ss, t, ',');
    std::getline(ss, hub, ',');
    const long long tn = std::stoll(t);
    EXPECT_GE(tn, last_t);
    last_t = tn;
    ++rows;
    upper_rows += hub == "upper" ? 1 : 0;
  }
  EXPECT_EQ(rows, 2 * frames * nodes);
  EXPECT_EQ(upper_rows, frames * nodes);
  std::filesystem::remove(csv);
}

TEST(MqttBroker, AnUnreachableBrokerIsAClearError) {
  try {
    MqttClient c("x", BrokerAddress::parse("127.0.0.1:1"), 300ms);
    FAIL() << "connected to port 1";
  } catch (const MqttError& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(BrokerAddress::parse("host:99999"), MqttError);
  EXPECT_EQ(BrokerAddress::parse("example:1884").port, 1884);
  EXPECT_THROW(check_hub_id("a/b"), MqttError);
}

}  // namespace

namespace {

using namespace mimu::net;
using namespace std::chrono_literals;

TEST(ClockSync, FitsOffsetAndDriftThroughTheFastestExchanges) {
  // Master = local + 3 s + 100 ppm; delays of 50 us plus exponential jitter
  // (mean 300 us) on each way, independently: asymmetric in most exchanges.
  std::mt19937_64 rng(7);
  std::exponential_distribution<double> jitter(1.0 / 300e3);
  ClockSync sync(128);
  const double offset = 3e9, drift = 100e-6;
  for (int i = 0; i < 200; ++i) {
    const double t1 = 1e9 + i * 50e6;  // local, every 50 ms
    const double up = 50e3 + jitter(rng), down = 50e3 + jitter(rng);
    const double t2 = (t1 + up) + offset + drift * (t1 + up);
    const double t3 = t1 + up + down;
    sync.add({static_cast<std::int64_t>(t1), static_cast<std::int64_t>(t2),
              static_cast<std::int64_t>(t3)});
  }
  const double t = 1e9 + 200 * 50e6;
  const double truth = t + offset + drift * t;
  EXPECT_NEAR(static_cast<double>(sync.to_master(static_cast<std::int64_t>(t))), truth, 100e3);
  EXPECT_NEAR(sync.drift_ppm(), 100.0, 20.0);
}

TEST(ClockSync, AFollowerHubTracksADriftingMasterThroughTheBrokerWithin1ms) {
  LocalBroker broker;
  const SimulatedClock master_clock(1.5, 40.0), follower_clock(-2.5, -80.0);
  SyncMaster master(broker.address(), "upper", master_clock.fn());
  SyncFollower follower(broker.address(), "lower", "upper", follower_clock.fn(), 20ms);
  ASSERT_TRUE(follower.wait_ready(5s));
  std::this_thread::sleep_for(1s);
  double worst = 0;
  for (int i = 0; i < 50; ++i) {
    const std::int64_t real = real_now_ns();
    const double err =
        static_cast<double>(follower.to_master(follower_clock.at(real)) - master_clock.at(real));
    worst = std::max(worst, std::abs(err));
    std::this_thread::sleep_for(20ms);
  }
  const ClockSync e = follower.estimate();
  std::printf(
      "sync: worst error %.1f us over 1 s, estimated drift %.1f ppm (true %.1f), best round trip "
      "%.1f us\n",
      worst * 1e-3, e.drift_ppm(), 40.0 - (-80.0),
      static_cast<double>(e.best_round_trip_ns()) * 1e-3);
  EXPECT_LT(worst, 1e6);  // the goal: below 1 ms
}

}  // namespace

namespace {

// Runs a command line, its output into `log`; returns the exit status.
int run_logged(const std::string& cmd, const std::filesystem::path& log) {
  return std::system((cmd + " > " + log.string() + " 2>&1").c_str());
}

std::uint64_t published_frames(const std::filesystem::path& log) {
  std::ifstream in(log);
  std::string line;
  while (std::getline(in, line)) {
    const auto at = line.find("published ");
    if (at != std::string::npos && line.find(" frames to the broker") != std::string::npos)
      return std::stoull(line.substr(at + 10));
  }
  return 0;
}

TEST(MqttBroker, TwoRealHubsPublishSynchronisedAndTheCollectorMergesEveryFrame) {
  LocalBroker broker;
  const std::string b = broker.address().to_string();
  CollectorOptions co;
  co.broker = broker.address();
  co.hubs = {"upper", "lower"};
  co.max_wait = 2000ms;  // the lower hub joins after its clock sync
  Collector collector(co);
  const auto dir = std::filesystem::temp_directory_path();
  const auto upper_log = dir / "mimu_hub_upper.log", lower_log = dir / "mimu_hub_lower.log";
  // A 3 s walk in a loop: the stream is what is tested, not the motion.
  const std::string hub =
      std::string(MIMU_CLI_PATH) + " hub --port 0 --nodes 7 --sim-loop 3 --mqtt " + b;
  // Both hubs simulate their sessions at once (seconds, in a sanitized
  // build); the master then outlives the follower's clock sync (at most 5 s)
  // and its 2 s of streaming even when the follower's simulation ends late.
  std::thread upper([&] {
    EXPECT_EQ(run_logged(hub + " --hub-id upper --sync-serve --duration 10", upper_log), 0);
  });
  std::this_thread::sleep_for(1500ms);  // the master answers sync requests first
  std::thread lower([&] {
    EXPECT_EQ(run_logged(hub + " --hub-id lower --sync-master upper --duration 2", lower_log), 0);
  });
  upper.join();
  lower.join();
  const std::uint64_t n_upper = published_frames(upper_log), n_lower = published_frames(lower_log);
  ASSERT_GT(n_upper, 3000u) << upper_log;
  ASSERT_GT(n_lower, 1500u) << lower_log;
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < deadline) {
    std::uint64_t got = 0;
    for (const auto& h : collector.status().hubs) got += h.frames;
    if (got >= n_upper + n_lower) break;
    std::this_thread::sleep_for(20ms);
  }
  collector.stop();
  const auto st = collector.status();
  ASSERT_EQ(st.hubs.size(), 2u);
  for (const auto& h : st.hubs) {
    EXPECT_EQ(h.frames, h.hub == "upper" ? n_upper : n_lower) << h.hub;
    EXPECT_EQ(h.lost, 0u) << h.hub;
    EXPECT_EQ(h.first_tick, 0u) << h.hub;
  }
  EXPECT_EQ(st.bad_messages, 0u);
  EXPECT_EQ(st.infos.at("upper").at("nodes").size(), 7u);
}

}  // namespace

// A broker outage mid-stream: the publisher neither throws nor stops. Every
// frame published from the outage on either reaches a subscriber once the
// broker is back (the client reconnects by itself, with back-off) or is
// counted as lost: exactly, frame for frame.
TEST(MqttBroker, APublisherResumesAfterABrokerOutageAndCountsWhatItLost) {
  LocalBroker broker;
  std::atomic<std::uint64_t> received{0};
  PublisherOptions po;
  po.hub_id = "outage";
  po.broker = broker.address();
  po.node_names = {"a", "b"};
  po.max_backlog_messages = 100;  // of the ~360 batches of the outage, the rest are lost
  StreamPublisher pub(po);
  std::unique_ptr<MqttClient> sub;
  // The batches' sequence numbers in the order they arrive.
  std::mutex seq_mutex;
  std::vector<std::uint32_t> seqs;
  const auto subscribe = [&] {
    sub = std::make_unique<MqttClient>("outage-sub", broker.address());
    sub->subscribe(orientation_topic("outage"), 1,
                   [&](const std::string&, std::span<const std::uint8_t> payload) {
                     ++received;
                     std::lock_guard lock(seq_mutex);
                     seqs.push_back(decode_batch(payload).seq);
                   });
    std::this_thread::sleep_for(200ms);
  };
  subscribe();
  std::uint64_t k = 0;
  const auto publish_for = [&](std::chrono::milliseconds d) {
    const auto until = std::chrono::steady_clock::now() + d;
    while (std::chrono::steady_clock::now() < until || k % po.frames_per_message != 0) {
      EXPECT_NO_THROW(pub.publish(frame(k, static_cast<std::int64_t>(k) * 1000000, 2), 1000.0f));
      ++k;
      std::this_thread::sleep_for(1ms);
    }
  };
  publish_for(500ms);
  EXPECT_TRUE(pub.wait_acknowledged(5s));
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(received.load() * po.frames_per_message, k) << "before the outage";
  broker.kill_now();
  sub.reset();
  received = 0;
  const std::uint64_t k0 = k;
  // The broker is away for 4.5 s: the publisher's retries (after 1, 3, 7 s)
  // then reconnect only after the new subscriber is in place.
  publish_for(4500ms);
  broker.restart();
  subscribe();
  const auto until = std::chrono::steady_clock::now() + 40s;
  const auto accounted = [&] { return received * po.frames_per_message + pub.frames_lost(); };
  while (std::chrono::steady_clock::now() < until &&
         (received < 20 || accounted() + 10 * po.frames_per_message < k - k0))
    publish_for(100ms);
  EXPECT_TRUE(pub.wait_acknowledged(10s));
  std::this_thread::sleep_for(500ms);
  EXPECT_GE(received.load(), 20u) << "the publisher never sent again after the outage";
  EXPECT_GT(pub.frames_lost(), 0u) << "a backlog past max_backlog_messages is dropped";
  EXPECT_EQ(accounted(), k - k0) << "received " << received << " messages, lost "
                                 << pub.frames_lost() << " frames of " << (k - k0);
  // In order: what was sent after the reconnect never overtakes what the
  // outage held back.
  sub.reset();
  for (std::size_t i = 1; i < seqs.size(); ++i)
    ASSERT_GT(seqs[i], seqs[i - 1]) << "batch " << seqs[i] << " arrived after " << seqs[i - 1];
}

namespace {

// A certificate authority, a broker certificate for 127.0.0.1, a client
// certificate and a mosquitto password file, made with openssl and
// mosquitto_passwd in a fresh folder.
struct SecureFiles {
  std::filesystem::path dir;
  std::string ca, server_cert, server_key, client_cert, client_key, passwd, password_file;
};

SecureFiles make_secure_files() {
  SecureFiles f;
  f.dir = std::filesystem::temp_directory_path() / fmt::format("mimu_mqtt_tls_{}", ::getpid());
  std::filesystem::remove_all(f.dir);
  std::filesystem::create_directories(f.dir);
  const auto p = [&](const char* n) { return (f.dir / n).string(); };
  f.ca = p("ca.crt");
  f.server_cert = p("server.crt");
  f.server_key = p("server.key");
  f.client_cert = p("client.crt");
  f.client_key = p("client.key");
  f.passwd = p("passwd");
  f.password_file = p("password.txt");
  const std::string ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
  const std::string cmd = fmt::format(
      "cd '{0}' && openssl req -x509 {1} -keyout ca.key -out ca.crt -days 2 -subj /CN=mimu-test-ca"
      " && openssl req {1} -keyout server.key -out server.csr -subj /CN=127.0.0.1"
      " && printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext"
      " && openssl x509 -req -in server.csr -CA ca.crt -CAkey ca.key -CAcreateserial"
      " -out server.crt -days 2 -extfile san.ext"
      " && openssl req {1} -keyout client.key -out client.csr -subj /CN=mimu-client"
      " && openssl x509 -req -in client.csr -CA ca.crt -CAkey ca.key -CAcreateserial"
      " -out client.crt -days 2"
      " && mosquitto_passwd -b -c passwd mimu 'c0rrect horse'"
      // The broker drops root for its own user, which must read these.
      " && chmod 644 ca.crt server.crt server.key passwd > /dev/null 2>&1",
      f.dir.string(), ec);
  if (std::system((cmd + " > /dev/null 2>&1").c_str()) != 0) f.dir.clear();
  { std::ofstream(f.password_file) << "c0rrect horse\n"; }
  return f;
}

// A broker on those files: the password file, and a TLS listener that
// requires a client certificate signed by the test's authority.
LocalBrokerSecurity broker_security(const SecureFiles& f) {
  LocalBrokerSecurity sec;
  sec.password_file = f.passwd;
  sec.ca = f.ca;
  sec.cert = f.server_cert;
  sec.key = f.server_key;
  sec.require_certificate = true;
  return sec;
}

}  // namespace

// A broker with a password file and a TLS listener that requires client
// certificates: the wrong password, no certificate and plain TCP are
// refused with the broker named; with everything right a hub's stream goes
// through, the broker is killed mid-stream and started again, the publisher
// resumes, every frame is either merged by the collector or counted lost by
// the publisher, and the collector writes the rest in time order.
TEST(MqttBroker, TlsAndPasswordABrokerRestartMidStreamIsCountedExactly) {
  const SecureFiles f = make_secure_files();
  ASSERT_FALSE(f.dir.empty()) << "openssl or mosquitto_passwd failed";
  LocalBroker broker("/usr/sbin/mosquitto", broker_security(f));
  BrokerAddress good = broker.address();
  add_credentials(good, "mimu", f.password_file, f.ca, f.client_cert, f.client_key);
  EXPECT_EQ(good.password, "c0rrect horse");
  {
    BrokerAddress b = good;
    b.password = "wrong";
    try {
      MqttClient c("bad-password", b, 3000ms);
      ADD_FAILURE() << "a wrong password was accepted";
    } catch (const MqttError& e) {
      EXPECT_NE(std::string(e.what()).find(good.to_string()), std::string::npos) << e.what();
    }
    b = good;
    b.tls_cert.clear();
    b.tls_key.clear();
    EXPECT_THROW(MqttClient("no-certificate", b, 2000ms), MqttError);
    b = broker.address();  // plain TCP to the TLS listener
    b.username = "mimu";
    b.password = "c0rrect horse";
    EXPECT_THROW(MqttClient("plain", b, 2000ms), MqttError);
    b = good;
    b.tls_key.clear();
    EXPECT_THROW(MqttClient("half", b, 2000ms), MqttError);  // refused before connecting
    EXPECT_THROW(add_credentials(b, "mimu", (f.dir / "none.txt").string(), "", "", ""), MqttError);
  }

  const auto csv_a = f.dir / "before.csv", csv_b = f.dir / "after.csv";
  const auto collector_options = [&](const std::filesystem::path& csv) {
    CollectorOptions co;
    co.broker = good;
    co.output_csv = csv.string();
    co.max_wait = 300ms;
    co.hubs = {"secure"};
    return co;
  };
  auto before = std::make_unique<Collector>(collector_options(csv_a));
  PublisherOptions po;
  po.hub_id = "secure";
  po.broker = good;
  po.node_names = {"a", "b"};
  po.max_backlog_messages = 100;  // of the ~360 batches of the outage, the rest are lost
  StreamPublisher pub(po);
  std::uint64_t k = 0;
  const auto publish_for = [&](std::chrono::milliseconds d) {
    const auto until = std::chrono::steady_clock::now() + d;
    while (std::chrono::steady_clock::now() < until || k % po.frames_per_message != 0) {
      EXPECT_NO_THROW(pub.publish(frame(k, static_cast<std::int64_t>(k) * 1000000, 2), 1000.0f));
      ++k;
      std::this_thread::sleep_for(1ms);
    }
  };
  const auto frames_of = [](const Collector& c) {
    std::uint64_t n = 0;
    for (const auto& h : c.status().hubs) n += h.frames;
    return n;
  };
  publish_for(500ms);
  EXPECT_TRUE(pub.wait_acknowledged(5s));
  const std::uint64_t k0 = k;
  for (int i = 0; i < 200 && frames_of(*before) < k0; ++i) std::this_thread::sleep_for(20ms);
  broker.kill_now();
  before->stop();
  const auto st_a = before->status();
  ASSERT_EQ(st_a.hubs.size(), 1u);
  EXPECT_EQ(st_a.hubs[0].frames, k0);
  EXPECT_EQ(st_a.hubs[0].lost, 0u);
  before.reset();
  // The broker is away for 4.5 s: the publisher's retries (after 1, 3, 7 s)
  // then reconnect only after the new collector has subscribed.
  publish_for(4500ms);
  broker.restart();
  Collector after(collector_options(csv_b));
  const auto until = std::chrono::steady_clock::now() + 40s;
  while (std::chrono::steady_clock::now() < until &&
         frames_of(after) + pub.frames_lost() + 10 * po.frames_per_message < k - k0)
    publish_for(100ms);
  // Generous waits: under a loaded sanitizer run the collector's last
  // batches can arrive seconds after the publisher's acknowledgements.
  EXPECT_TRUE(pub.wait_acknowledged(20s));
  for (int i = 0; i < 1500 && frames_of(after) + pub.frames_lost() < k - k0; ++i)
    std::this_thread::sleep_for(20ms);
  after.stop();
  const auto st = after.status();
  ASSERT_EQ(st.hubs.size(), 1u);
  const auto& h = st.hubs[0];
  EXPECT_GT(pub.frames_lost(), 0u) << "a backlog past max_backlog_messages is dropped";
  EXPECT_GT(h.frames, 20u * po.frames_per_message) << "the publisher never sent again";
  EXPECT_EQ(h.frames + pub.frames_lost(), k - k0) << "every frame merged or counted lost";
  // The collector sees the loss as ticks missing after the outage began.
  EXPECT_EQ((h.first_tick - k0) + h.lost, pub.frames_lost());
  EXPECT_EQ(h.out_of_order, 0u);
  EXPECT_EQ(h.last_tick, k - 1);
  std::ifstream in(csv_b);
  std::string line;
  std::getline(in, line);
  long long last_t = -1;
  std::uint64_t rows = 0;
  while (std::getline(in, line)) {
    const long long t = std::stoll(line.substr(0, line.find(',')));
    EXPECT_GE(t, last_t);
    last_t = t;
    ++rows;
  }
  EXPECT_EQ(rows, h.frames * 2);
  std::filesystem::remove_all(f.dir);
}

}  // namespace net_mqtt_test

namespace net_mqtt_test {

namespace {

// The last "frames F  lost X" of `mimu collect`'s status lines.
std::pair<std::uint64_t, std::uint64_t> collected(const std::filesystem::path& log) {
  std::ifstream in(log);
  std::string line;
  std::pair<std::uint64_t, std::uint64_t> last{0, 0};
  while (std::getline(in, line)) {
    const auto f = line.find(" frames "), l = line.find(" lost ");
    if (line.rfind("collect:", 0) == 0 && f != std::string::npos && l != std::string::npos)
      last = {std::stoull(line.substr(f + 8)), std::stoull(line.substr(l + 6))};
  }
  return last;
}

// The hub's own count of frames lost while the broker was away.
std::uint64_t hub_lost_frames(const std::filesystem::path& log) {
  std::ifstream in(log);
  std::string line;
  while (std::getline(in, line)) {
    const auto at = line.find(" dropped in the hub's queue, ");
    if (line.rfind("published ", 0) == 0 && at != std::string::npos)
      return std::stoull(line.substr(at + 29));
  }
  return ~std::uint64_t{0};
}

}  // namespace

// The commands a lab runs, `mimu hub --mqtt` and `mimu collect`, over TLS
// with a password, while the broker is killed mid-stream and started again.
// The batches the outage held back must reach the collector before anything
// newer: a batch that overtook them once made the collector count the whole
// backlog as lost and then merge it late, out of time order.
TEST(MqttBroker, TheHubAndCollectCommandsOverTlsMergeInOrderAcrossABrokerRestart) {
  const SecureFiles f = make_secure_files();
  ASSERT_FALSE(f.dir.empty()) << "openssl or mosquitto_passwd failed";
  LocalBroker broker("/usr/sbin/mosquitto", broker_security(f));
  const std::string addr = broker.address().to_string();
  const std::string cred = fmt::format(
      " --mqtt-user mimu --mqtt-password-file {} --mqtt-ca {} --mqtt-cert {} --mqtt-key {}",
      f.password_file, f.ca, f.client_cert, f.client_key);
  const auto csv = f.dir / "merged.csv", hub_log = f.dir / "hub.log",
             collect_log = f.dir / "collect.log";
  const std::string cli = MIMU_CLI_PATH;
  std::thread collect([&] {
    EXPECT_EQ(run_logged(cli + " collect --broker " + addr + cred + " --hub lab -o " +
                             csv.string() + " --duration 26",
                         collect_log),
              0);
  });
  std::this_thread::sleep_for(1500ms);  // subscribed before the hub's first frame
  std::thread hub([&] {
    EXPECT_EQ(run_logged(cli + " hub --port 0 --nodes 2 --rate 200 --sim-loop 3 --mqtt " + addr +
                             cred + " --hub-id lab --duration 15",
                         hub_log),
              0);
  });
  // The broker goes away once the stream has run for 4.5 s (1800 rows), for 4.5 s.
  const auto rows = [&] {
    std::ifstream in(csv);
    return std::count(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>(), '\n');
  };
  for (int i = 0; i < 300 && rows() < 1800; ++i) std::this_thread::sleep_for(100ms);
  ASSERT_GE(rows(), 1800) << "the stream never started";
  broker.kill_now();
  std::this_thread::sleep_for(4500ms);
  broker.restart();
  hub.join();
  collect.join();

  const std::uint64_t published = published_frames(hub_log), hub_lost = hub_lost_frames(hub_log);
  const auto [frames, lost] = collected(collect_log);
  ASSERT_GT(published, 1000u) << hub_log;
  ASSERT_NE(hub_lost, ~std::uint64_t{0}) << hub_log;
  // Each node's ticks once each and rising, the rows' times never falling.
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  long long last_t = std::numeric_limits<long long>::min();
  std::map<int, long long> last_tick;
  std::uint64_t n_rows = 0, first_tick = 1;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string t, hub_id, tick, node;
    std::getline(ss, t, ',');
    std::getline(ss, hub_id, ',');
    std::getline(ss, tick, ',');
    std::getline(ss, node, ',');
    const long long tk = std::stoll(tick);
    const int nd = std::stoi(node);
    ASSERT_GE(std::stoll(t), last_t) << "row " << n_rows << ": time went back";
    last_t = std::stoll(t);
    if (last_tick.count(nd) != 0) {
      ASSERT_GT(tk, last_tick[nd]) << "node " << nd;
    }
    if (n_rows == 0) first_tick = static_cast<std::uint64_t>(tk);
    last_tick[nd] = tk;
    ++n_rows;
  }
  EXPECT_EQ(first_tick, 0u) << "the collector missed the stream's start";
  EXPECT_EQ(n_rows, 2 * frames);
  // Every tick the hub wrote is merged or counted lost, once: the collector's
  // count of missing ticks is at least the hub's own (more only if the broker
  // came back to the hub before the collector had subscribed again).
  EXPECT_EQ(frames + lost, published + hub_lost)
      << "merged " << frames << ", counted lost " << lost << "; the hub published " << published
      << " and lost " << hub_lost;
  EXPECT_GE(lost, hub_lost);
  std::filesystem::remove_all(f.dir);
}

}  // namespace net_mqtt_test
