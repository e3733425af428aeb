// The live hub's body and calibration requests against a real `mimu hub`
// process with the simulated suit: heading reset (with and without the
// token), the body calibration from a still N-pose then walking (in-process,
// against the simulated truth: the knee, every segment with the stance tilt
// correction, the joints unchanged by it), and a node's magnetometer
// calibration from a hand-held sweep, written and applied only when the
// quality gate passes.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>

#include "mimu/body/calibration.hpp"
#include "mimu/body/joint_angles.hpp"
#include "mimu/hub/hub.hpp"
#include "mimu/hub/server/hub_client.hpp"
#include "mimu/math/quaternion.hpp"

namespace hub_live_test {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

namespace {

constexpr const char* kToken = "live-test-token-0123456789";

/// `mimu hub` as a child process (stdout and stderr to a file), killed at the end.
struct HubProcess {
  pid_t pid = -1;
  fs::path dir, out;
  std::uint16_t port = 0;

  explicit HubProcess(const std::string& name) {
    dir = fs::temp_directory_path() / ("mimu_hub_live_" + std::to_string(getpid()) + "_" + name);
    fs::remove_all(dir);
    fs::create_directories(dir);
    out = dir / "hub.txt";
    { std::ofstream(dir / "token.txt") << kToken << "\n"; }
    const std::vector<std::string> args = {
        MIMU_CLI_PATH,  "hub",       "--port", "0", "--token-file", (dir / "token.txt").string(),
        "--record-dir", dir.string()};
    pid = fork();
    if (pid == 0) {
      std::FILE* f = std::freopen(out.c_str(), "w", stdout);
      (void)f;
      dup2(fileno(stdout), 2);
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    const std::regex re("listening on 127\\.0\\.0\\.1:([0-9]+)");
    for (int i = 0; i < 2400 && port == 0; ++i) {  // the sanitized build simulates for a while
      std::smatch m;
      const std::string s = output();
      if (std::regex_search(s, m, re)) port = static_cast<std::uint16_t>(std::stoi(m[1].str()));
      std::this_thread::sleep_for(50ms);
    }
  }
  std::string output() const {
    std::ifstream in(out);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  mimu::hub::HubClient client(bool with_token) const {
    mimu::hub::ClientOptions o;
    o.port = port;
    if (with_token) o.token = kToken;
    o.timeout = 20s;
    return mimu::hub::HubClient(o);
  }
  ~HubProcess() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

using Quatd = mimu::math::Quat<double>;

Quatd quat(const json& q) {
  return Quatd(q[0], q[1], q[2], q[3]);
}

// Heading of a segment: its anterior axis (x) on the horizontal, deg from East to North.
double heading_deg(const json& q) {
  const Eigen::Vector3d x = mimu::math::rotate<double>(quat(q), Eigen::Vector3d::UnitX());
  return std::atan2(x.y(), x.x()) * 180.0 / M_PI;
}

double wrap_deg(double a) {
  return std::remainder(a, 360.0);
}

/// Polls `op` until pred(reply) or the timeout; returns the last reply.
template <typename Pred>
json poll(mimu::hub::HubClient& c, const std::string& op, Pred pred, std::chrono::seconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  json r;
  do {
    r = c.request(op);
    if (pred(r)) break;
    std::this_thread::sleep_for(200ms);
  } while (std::chrono::steady_clock::now() < until);
  return r;
}

}  // namespace

TEST(HubLive, HeadingResetNeedsTheTokenAndTurnsEverySegmentOntoTheTarget) {
  HubProcess hub("reset");
  ASSERT_NE(hub.port, 0) << hub.output();
  auto watcher = hub.client(false);
  const json before = poll(
      watcher, "body", [](const json& r) { return r["pose"].is_object(); }, 10s);
  ASSERT_TRUE(before["pose"].is_object()) << before.dump();
  ASSERT_EQ(before["pose"]["segments"].size(), 7u);
  EXPECT_EQ(before["calibration"]["source"], "nominal");

  const json refused = watcher.request("heading_reset");
  EXPECT_FALSE(refused["ok"].get<bool>());
  EXPECT_NE(refused["error"].get<std::string>().find("token"), std::string::npos);

  // Aim 60 degrees away from the pelvis' current heading, so that the reset
  // must change it.
  const double target = wrap_deg(heading_deg(before["pose"]["segments"][0]["q"]) + 60.0);
  auto admin = hub.client(true);
  const json reset = admin.request("heading_reset", {{"target_deg", target}});
  ASSERT_TRUE(reset["ok"].get<bool>()) << reset.dump();
  EXPECT_NEAR(wrap_deg(reset["heading_deg"].get<double>() - target), 0.0, 1e-6);
  // A few milliseconds later every segment still faces the target: the gait
  // turns a segment about the vertical by a few degrees at most in that time.
  const json after = admin.request("body");
  ASSERT_TRUE(after["pose"].is_object());
  EXPECT_GT(after["pose"]["tick"].get<std::uint64_t>(), 0u);
  for (const auto& s : after["pose"]["segments"]) {
    const double h = heading_deg(s["q"]);
    // Segments swing in the sagittal plane: their heading stays near the
    // target unless the anterior axis points near the vertical.
    const Eigen::Vector3d x = mimu::math::rotate<double>(quat(s["q"]), Eigen::Vector3d::UnitX());
    if (std::abs(x.z()) < 0.8) {
      EXPECT_NEAR(wrap_deg(h - target), 0.0, 15.0) << s.dump();
    }
  }
  // The body calibration changes the hub too: refused without the token.
  const json bad = watcher.request("body_calibrate");
  EXPECT_FALSE(bad["ok"].get<bool>());
}

// Simulator segment frame (x forward, y left, z up in the N-pose) to ISB (x
// anterior, y superior, z right): the columns are the ISB axes.
Quatd sim_to_isb() {
  Eigen::Matrix3d isb;
  isb.col(0) = Eigen::Vector3d::UnitX();
  isb.col(1) = Eigen::Vector3d::UnitZ();
  isb.col(2) = -Eigen::Vector3d::UnitY();
  return mimu::math::quat_from_rotation_matrix<double>(isb);
}

// Angle between the earth's vertical seen in two orientations of a segment
// (the tilt part of their difference, blind to heading), rad.
double inclination_between(const Quatd& a, const Quatd& b) {
  const Eigen::Vector3d za = mimu::math::rotate_inverse<double>(a, Eigen::Vector3d::UnitZ());
  const Eigen::Vector3d zb = mimu::math::rotate_inverse<double>(b, Eigen::Vector3d::UnitZ());
  return std::atan2(za.cross(zb).norm(), za.dot(zb));
}

// Live segment orientations against the truth, with and without the stance
// tilt correction: per segment, sums of squared errors (rad^2).
struct SegmentErrors {
  std::vector<double> total, total_raw, incl, incl_raw;
  std::size_t samples = 0;
  double worst_angle_change_deg = 0;  // live joint angles against those without the correction
  double rms(const std::vector<double>& v, std::size_t i) const {
    return std::sqrt(v[i] / static_cast<double>(samples)) * 180.0 / M_PI;
  }
};

// The right knee's flexion on the acquisition thread, every 10th tick: the
// hub's live pose of the tick and the simulated truth of the same tick (the
// true thigh and shank orientations, in the ISB axes the body model uses, so
// that the body layer's own decomposition gives the truth). With a model and
// its calibration, every segment of the pose against the truth too, and
// against the segments as the calibration alone gives them (no stance tilt
// correction), with the joint angles of those.
struct KneeRecorder : mimu::hub::FrameConsumer {
  mimu::hub::Hub* hub = nullptr;
  std::size_t joint = 0;
  std::atomic<bool> on{false};
  std::mutex mu;
  std::vector<std::pair<double, double>> live_truth;  // deg

  // Through the calibration: the largest angle between a node's filter
  // orientation and its true one.
  std::atomic<bool> calibrating{false};
  double worst_node_deg = 0;  // guarded by mu

  std::atomic<std::uint64_t> last_tick{0};

  // Set before `on`.
  const mimu::body::BodyModel* model = nullptr;
  std::optional<mimu::body::BodyCalibration> cal;
  std::vector<std::size_t> node_of_segment;
  SegmentErrors seg;  // guarded by mu

  void compare_segments(const mimu::hub::Frame& f, const json& p) {
    const std::size_t n = model->segments.size();
    std::vector<Quatd> raw(n);
    SegmentErrors& e = seg;  // under mu
    e.total.resize(n), e.total_raw.resize(n), e.incl.resize(n), e.incl_raw.resize(n);
    mimu::hub::SimChainSource* sim = hub->sim_source();
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t k = node_of_segment[i];
      raw[i] = cal->segment_orientation(i, f.nodes[k].quat);
      const Quatd live = quat(p["segments"][i]["q"]);
      const Quatd truth = mimu::math::quat_multiply<double>(sim->truth_segment(k), sim_to_isb());
      const double a = mimu::math::quat_angle_between<double>(live, truth);
      const double b = mimu::math::quat_angle_between<double>(raw[i], truth);
      const double c = inclination_between(live, truth), d = inclination_between(raw[i], truth);
      e.total[i] += a * a, e.total_raw[i] += b * b, e.incl[i] += c * c, e.incl_raw[i] += d * d;
    }
    std::size_t jj = 0;
    for (const int j : model->joints()) {
      const auto& s = model->segments[static_cast<std::size_t>(j)];
      const auto a =
          mimu::body::joint_angles(s.joint_type, s.side, raw[static_cast<std::size_t>(s.parent)],
                                   raw[static_cast<std::size_t>(j)]);
      for (int c = 0; c < 3; ++c)
        e.worst_angle_change_deg =
            std::max(e.worst_angle_change_deg,
                     std::abs(wrap_deg(p["angles"][jj][c].get<double>() - a.deg[c])));
      ++jj;
    }
    ++e.samples;
  }

  void offer(const mimu::hub::FrameEvent& ev) override {
    last_tick = ev.frame->tick;
    if (calibrating && ev.frame->tick % 10 == 0) {
      double worst = 0;
      for (std::size_t i = 0; i < ev.frame->nodes.size(); ++i)
        worst = std::max(worst, mimu::math::quat_angle_between<double>(
                                    ev.frame->nodes[i].quat, hub->sim_source()->truth(i)));
      std::lock_guard lock(mu);
      worst_node_deg = std::max(worst_node_deg, worst * 180.0 / M_PI);
    }
    if (!on || ev.frame->tick % 10 != 0) return;
    const json p = hub->control().live_body()->pose(*ev.frame);
    if (p.is_null()) return;
    const Quatd to_isb = sim_to_isb();
    mimu::hub::SimChainSource* sim = hub->sim_source();
    const Quatd thigh = mimu::math::quat_multiply<double>(sim->truth_segment(1), to_isb);
    const Quatd shank = mimu::math::quat_multiply<double>(sim->truth_segment(2), to_isb);
    const double truth = mimu::body::joint_angles(mimu::body::JointType::kKnee,
                                                  mimu::body::Side::kRight, thigh, shank)
                             .deg[0];
    std::lock_guard lock(mu);
    live_truth.emplace_back(p["angles"][joint][0].get<double>(), truth);
    if (model && cal) compare_segments(*ev.frame, p);
  }
};

TEST(HubLive, BodyCalibratesFromStandingStillThenWalking) {
  // In-process, so that the simulated truth of every tick can be read beside
  // the hub's pose of it; the requests still go through the protocol.
  const fs::path dir = fs::temp_directory_path() / ("mimu_hub_live_" + std::to_string(getpid()));
  fs::create_directories(dir);
  mimu::hub::HubOptions o;
  o.server.port = 0;
  o.token = kToken;
  o.record_dir = dir;
  o.body_model = fs::path(MIMU_SOURCE_DIR) / "config/body/lower_body.json";
  mimu::hub::Hub hub(o);
  auto rec = std::make_shared<KneeRecorder>();
  rec->hub = &hub;
  hub.pipeline().add_consumer(rec);
  hub.start();
  mimu::hub::ClientOptions co;
  co.port = hub.port();
  co.token = kToken;
  co.timeout = 20s;
  mimu::hub::HubClient admin(co);

  // Walking first, so that the subject must stop for the still phase: the
  // calibration then rests on how the simulated suit stops, as a real one.
  // 5.5 s of the hub's own time (1 kHz ticks), at full pace by then; a
  // loaded sanitizer run can play slower than the wall clock.
  for (int i = 0; i < 1200 && rec->last_tick < 5500; ++i) std::this_thread::sleep_for(50ms);
  ASSERT_GE(rec->last_tick.load(), 5500u) << "the hub did not play 5.5 s within a minute";
  const json bad = admin.request("body_calibrate", {{"static_s", 0.2}});
  EXPECT_FALSE(bad["ok"].get<bool>());
  rec->calibrating = true;
  const json started = admin.request("body_calibrate", {{"static_s", 3.0}, {"functional_s", 6.0}});
  ASSERT_TRUE(started["ok"].get<bool>()) << started.dump();
  const json again = admin.request("body_calibrate");
  EXPECT_FALSE(again["ok"].get<bool>());  // one at a time
  // While still: the simulated subject stands, the joints hardly move.
  std::this_thread::sleep_for(1500ms);
  const json still = admin.request("body");
  EXPECT_EQ(still["calibration"]["phase"], "still");
  const json done = poll(
      admin, "body",
      [](const json& r) {
        return r["calibration"]["calibrations"].get<int>() >= 1 ||
               !r["calibration"]["error"].get<std::string>().empty();
      },
      90s);
  rec->calibrating = false;
  ASSERT_EQ(done["calibration"]["error"], "") << done.dump();
  {
    // The subject slows into the N-pose and walks on with motion its gyros
    // see: every filter stays on the truth (measured: 2.3 deg at most; a
    // jump into the rest pose left them 35-47 deg off).
    std::lock_guard lock(rec->mu);
    EXPECT_LT(rec->worst_node_deg, 5.0);
    std::printf("filters through the calibration: at most %.2f deg from the truth\n",
                rec->worst_node_deg);
  }
  EXPECT_EQ(done["calibration"]["source"], "calibrated");
  EXPECT_EQ(done["calibration"]["method"], "static+functional");
  std::size_t knee = 99;
  for (std::size_t j = 0; j < done["joints"].size(); ++j)
    if (done["joints"][j]["name"] == "knee_r") knee = j;
  ASSERT_LT(knee, 6u);

  // Walking on: 3 s of the right knee, the hub's angle against the truth of
  // the same tick. The zero and the excursion both count: the live knee
  // must follow the simulated one through the gait (about 0 to 60 degrees).
  // Every segment against the truth too, and against the segments of the
  // calibration alone (what the live body served before the stance tilt
  // correction), on the same ticks.
  const auto model = mimu::body::read_body_model(
      (fs::path(MIMU_SOURCE_DIR) / "config/body/lower_body.json").string());
  const json cal_reply = admin.request("body", {{"calibration", true}});
  ASSERT_TRUE(cal_reply["calibration_file"].is_object()) << cal_reply.dump();
  rec->model = &model;
  rec->cal = mimu::body::calibration_from_json(cal_reply["calibration_file"], "live", &model);
  const auto nodes = hub.pipeline().nodes();
  for (const auto& sg : model.segments) {
    std::size_t k = 0;
    while (k < nodes.size() && nodes[k].name != sg.node) ++k;
    ASSERT_LT(k, nodes.size()) << sg.node;
    rec->node_of_segment.push_back(k);
  }
  rec->joint = knee;
  rec->on = true;
  std::this_thread::sleep_for(3s);
  rec->on = false;
  std::vector<std::pair<double, double>> kt;
  SegmentErrors se;
  {
    std::lock_guard lock(rec->mu);
    kt = rec->live_truth;
    se = rec->seg;
  }
  ASSERT_GE(se.samples, 50u);
  for (std::size_t i = 0; i < model.segments.size(); ++i)
    std::printf(
        "%-8s live vs truth: %.2f deg (inclination %.2f), without the stance tilt correction "
        "%.2f (%.2f)\n",
        model.segments[i].name.c_str(), se.rms(se.total, i), se.rms(se.incl, i),
        se.rms(se.total_raw, i), se.rms(se.incl_raw, i));
  std::printf("joint angles against those without the correction: at most %.4f deg apart\n",
              se.worst_angle_change_deg);
  // The stance tilt correction levels the chain from the feet's stances
  // (measured, Release: inclination RMS pelvis 0.14 deg, feet 0.47 / 0.49,
  // the others 0.24-0.41; without it 0.91, 1.11 / 1.11 and 1.03-1.13), and
  // so takes from every segment's whole error too.
  for (std::size_t i = 0; i < model.segments.size(); ++i) {
    const std::string& name = model.segments[i].name;
    EXPECT_LT(se.rms(se.incl, i), name == "pelvis" ? 0.4 : 0.7) << name;
    EXPECT_LT(se.rms(se.total, i), se.rms(se.total_raw, i)) << name;
  }
  // It turns every segment of the chain together: the joints stay those of
  // the calibration.
  EXPECT_LT(se.worst_angle_change_deg, 0.01);
  ASSERT_GE(kt.size(), 50u);
  double lo = 1e9, hi = -1e9, tlo = 1e9, thi = -1e9, worst = 0, mean = 0;
  for (const auto& [live, truth] : kt) {
    lo = std::min(lo, live);
    hi = std::max(hi, live);
    tlo = std::min(tlo, truth);
    thi = std::max(thi, truth);
    worst = std::max(worst, std::abs(live - truth));
    mean += (live - truth) / static_cast<double>(kt.size());
  }
  const std::string range =
      fmt::format("live {:.1f} .. {:.1f}, truth {:.1f} .. {:.1f} deg", lo, hi, tlo, thi);
  // The truth walks: the sample covers the stance and the swing.
  EXPECT_LT(tlo, 10.0) << range;
  EXPECT_GT(thi, 40.0) << range;
  // Measured (Release): offset -0.2 deg, largest difference 0.8 deg.
  EXPECT_LT(std::abs(mean), 2.0) << range;
  EXPECT_LT(worst, 5.0) << range;
  EXPECT_GT(lo, -10.0) << range;
  EXPECT_LT(hi, 75.0) << range;
  std::printf(
      "knee_r after the live calibration: %s, offset %.2f, largest difference %.2f deg (%zu "
      "ticks)\n",
      range.c_str(), mean, worst, kt.size());
  const json st = admin.request("status");
  EXPECT_EQ(st["body"]["source"], "calibrated");
  hub.stop();
  std::error_code ec;
  fs::remove_all(dir, ec);
}

TEST(HubLive, MagnetometerSweepIsAppliedOnlyWhenTheGatePasses) {
  HubProcess hub("mag");
  ASSERT_NE(hub.port, 0) << hub.output();
  auto admin = hub.client(true);
  const std::size_t node = 2;
  const json truth = admin.request("get_calibration", {{"node", node}})["calibration"];
  // The node forgets its magnetometer calibration (S = I, b = 0).
  json blank = truth;
  blank["mag"] = {{"S", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}, {"b", {0, 0, 0}}};
  ASSERT_TRUE(
      admin.request("set_calibration", {{"node", node}, {"calibration", blank}})["ok"].get<bool>());

  // A sweep stopped after a second covers too little of the sphere: refused,
  // nothing written or applied.
  ASSERT_TRUE(
      admin.request("mag_calibrate", {{"node", node}, {"action", "start"}})["ok"].get<bool>());
  std::this_thread::sleep_for(1s);
  ASSERT_TRUE(admin.request("mag_calibrate", {{"action", "stop"}})["ok"].get<bool>());
  json st = poll(
      admin, "status", [](const json& r) { return r["mag_calibration"]["phase"] == "idle"; }, 60s);
  EXPECT_FALSE(st["mag_calibration"]["last"]["applied"].get<bool>())
      << st["mag_calibration"].dump();
  EXPECT_FALSE(fs::exists(hub.dir / "node2_magcal.json"));
  EXPECT_EQ(admin.request("get_calibration", {{"node", node}})["calibration"]["mag"], blank["mag"]);

  // A full sweep: the coverage grows as it fills, then the fit passes.
  ASSERT_TRUE(
      admin.request("mag_calibrate", {{"node", node}, {"action", "start"}})["ok"].get<bool>());
  std::vector<double> coverage;
  for (int i = 0; i < 450; ++i) {
    std::this_thread::sleep_for(200ms);
    st = admin.request("status");
    coverage.push_back(st["mag_calibration"]["coverage"].get<double>());
    if (coverage.back() > 0.85) break;
  }
  ASSERT_GE(coverage.size(), 3u);
  EXPECT_LT(coverage[1], coverage.back());
  EXPECT_GT(coverage.back(), 0.7);
  ASSERT_TRUE(admin.request("mag_calibrate", {{"action", "stop"}})["ok"].get<bool>());
  st = poll(
      admin, "status", [](const json& r) { return r["mag_calibration"]["phase"] == "idle"; }, 120s);
  const json last = st["mag_calibration"]["last"];
  ASSERT_TRUE(last["passed"].get<bool>()) << last.dump();
  EXPECT_TRUE(last["applied"].get<bool>());
  EXPECT_TRUE(fs::exists(hub.dir / "node2_magcal.json"));
  EXPECT_TRUE(fs::exists(hub.dir / "node2_magcal.bin"));
  // A later status and get_calibration show it applied, and it is the
  // node's own sensor: hard iron within 1 uT of the simulated truth.
  const json now = admin.request("get_calibration", {{"node", node}})["calibration"];
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(now["mag"]["b"][k].get<double>(), truth["mag"]["b"][k].get<double>(), 1.0)
        << now.dump();
  EXPECT_NE(now["mag"], blank["mag"]);
}

}  // namespace hub_live_test
