// The body chain on a real person: the qmt full-body recording (16 IMUs,
// gyroscope + accelerometer, 100 Hz; ../shared/data/qmt/README.md), 6D, with
// nothing but `mimu body` commands and the shipped qmt node maps. Checks the
// physiological behaviour the README describes (there is no optical
// reference) and the automatic segment frames against qmt's hand-tuned ones.
// Skipped when the data is absent.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "helpers/cli_run.hpp"
#include "mimu/body/calibration.hpp"
#include "mimu/body/session_files.hpp"
#include "mimu/math/quaternion.hpp"
#include "mimu/sim/soft_tissue.hpp"

namespace body_qmt_test {

namespace {

namespace fs = std::filesystem;

using mimu::test::CliResult;

CliResult run(const std::string& args) {
  return mimu::test::run_cli(args);
}

const fs::path kData = fs::path(MIMU_SOURCE_DIR) / ".." / "shared" / "data" / "qmt";
const std::string kSource = MIMU_SOURCE_DIR;

struct Csv {
  std::vector<std::string> names;
  std::vector<std::vector<double>> cols;
  const std::vector<double>& col(const std::string& n) const {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return cols[i];
    throw std::runtime_error("no column " + n);
  }
};

Csv read_csv(const fs::path& p) {
  Csv c;
  std::ifstream in(p);
  std::string line, cell;
  std::getline(in, line);
  std::stringstream h(line);
  while (std::getline(h, cell, ',')) c.names.push_back(cell);
  c.cols.resize(c.names.size());
  while (std::getline(in, line)) {
    std::stringstream r(line);
    for (std::size_t i = 0; i < c.names.size() && std::getline(r, cell, ','); ++i)
      c.cols[i].push_back(std::stod(cell));
  }
  return c;
}

// Fraction of samples in [from, to) s with |v| <= limit.
double share_within(const Csv& c, const std::string& ch, double limit,
                    const std::vector<std::pair<double, double>>& spans) {
  const auto& t = c.col("time_s");
  const auto& v = c.col(ch);
  std::size_t in = 0, n = 0;
  for (std::size_t k = 0; k < t.size(); ++k)
    for (const auto& [a, b] : spans)
      if (t[k] >= a && t[k] < b) {
        ++n;
        if (std::abs(v[k]) <= limit) ++in;
      }
  return n == 0 ? 0.0 : static_cast<double>(in) / static_cast<double>(n);
}

double mean_over(const Csv& c, const std::string& ch, double a, double b) {
  const auto& t = c.col("time_s");
  const auto& v = c.col(ch);
  double s = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < t.size(); ++k)
    if (t[k] >= a && t[k] < b) {
      s += v[k];
      ++n;
    }
  return s / static_cast<double>(std::max<std::size_t>(n, 1));
}

// Swing peaks: maxima above 40 deg, at least 0.5 s apart.
std::vector<double> swing_peaks(const Csv& c, const std::string& ch, double a, double b) {
  const auto& t = c.col("time_s");
  const auto& v = c.col(ch);
  std::vector<double> peaks;
  double best = -1e9, best_t = 0;
  bool in_peak = false;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (t[k] < a || t[k] >= b) continue;
    if (v[k] > 40) {
      if (!in_peak || v[k] > best) {
        best = v[k];
        best_t = t[k];
      }
      in_peak = true;
    } else if (in_peak && v[k] < 25) {
      if (peaks.empty() || best_t - peaks.back() > 0.5) peaks.push_back(best_t);
      in_peak = false;
      best = -1e9;
    }
  }
  return peaks;
}

// qmt_hand_tuned.json's segments, by qmt's names.
nlohmann::json hand_tuned_segments() {
  std::ifstream in(kData / "qmt_hand_tuned.json");
  return nlohmann::json::parse(in).at("segments");
}

// The upper-body model's segments by qmt's names for them.
const std::map<std::string, std::string> kQmtUpperBodyNames = {
    {"thorax", "upper_back"},       {"head", "head"},         {"upper_arm_r", "upper_arm_right"},
    {"forearm_r", "forearm_right"}, {"hand_r", "hand_right"}, {"upper_arm_l", "upper_arm_left"},
    {"forearm_l", "forearm_left"},  {"hand_l", "hand_left"}};

class BodyQmt : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!fs::exists(kData / "full_body_walk.hdf5")) return;
    dir_ = fs::temp_directory_path() / ("mimu_body_qmt_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    lower_ = run("body calibrate " + file() + " --map " + kSource +
                 "/config/body/qmt_lower_body.map.json --static 0.2:2.0 --functional 56:75 -o " +
                 (dir_ / "lower.json").string());
    angles_ = run("body angles " + file() + " --map " + kSource +
                  "/config/body/qmt_lower_body.map.json --calibration " +
                  (dir_ / "lower.json").string() + " -o " + (dir_ / "lower.csv").string());
  }
  static void TearDownTestSuite() {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  void SetUp() override {
    if (!fs::exists(kData / "full_body_walk.hdf5")) GTEST_SKIP() << "no " << kData;
  }
  static std::string file() { return (kData / "full_body_walk.hdf5").string(); }
  // The upper-body model on the qmt arm sensors.
  static std::string upper_body_map() {
    return " --model " + kSource + "/config/body/upper_body.json --map " + kSource +
           "/config/body/qmt_upper_body.map.json";
  }
  // The upper-body calibration: the static N-pose and the arm swing of the walk.
  static CliResult calibrate_upper_body(const std::string& cal) {
    return run("body calibrate " + file() + upper_body_map() +
               " --static 0.2:2.0 --functional 56:75 -o " + cal);
  }
  static fs::path dir_;
  static CliResult lower_, angles_;
};
fs::path BodyQmt::dir_;
CliResult BodyQmt::lower_, BodyQmt::angles_;

// Walking without the gait initiation, the turn and the stop.
const std::vector<std::pair<double, double>> kWalking = {{58, 74}, {78, 97}};

TEST_F(BodyQmt, CalibratesIn6DFromTheMultiNodeFile) {
  ASSERT_EQ(lower_.status, 0) << lower_.output;
  EXPECT_NE(lower_.output.find("multi-node HDF5 file"), std::string::npos) << lower_.output;
  EXPECT_NE(lower_.output.find("6D (the recording has no magnetometer"), std::string::npos)
      << lower_.output;
  for (const char* s : {"thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l"})
    EXPECT_NE(lower_.output.find(std::string(s) + " "), std::string::npos);
  EXPECT_NE(lower_.output.find("functional (knee_r)"), std::string::npos) << lower_.output;
  EXPECT_NE(lower_.output.find("functional (ankle_l)"), std::string::npos) << lower_.output;
}

TEST_F(BodyQmt, SegmentFramesAgreeWithQmtsHandTunedOnes) {
  ASSERT_EQ(lower_.status, 0) << lower_.output;
  const auto cal = mimu::body::read_body_calibration((dir_ / "lower.json").string());
  const auto ref = hand_tuned_segments();
  const std::map<std::string, std::string> names = {
      {"pelvis", "hip"},        {"thigh_r", "upper_leg_right"}, {"shank_r", "lower_leg_right"},
      {"foot_r", "foot_right"}, {"thigh_l", "upper_leg_left"},  {"shank_l", "lower_leg_left"},
      {"foot_l", "foot_left"}};
  for (const auto& s : cal.segments) {
    const auto& r = ref.at(names.at(s.segment)).at("q_segment2sensor");
    const mimu::math::Quat<double> q(r[0].get<double>(), r[1].get<double>(), r[2].get<double>(),
                                     r[3].get<double>());
    const double deg =
        mimu::math::quat_angle_between<double>(q.normalized(), s.q_segment_in_sensor) * 180 /
        std::numbers::pi;
    // The reference is hand-tuned by eye; its own note expects an automatic
    // calibration within about 10-20 deg of it. Goal: 15 deg.
    EXPECT_LT(deg, 15.0) << s.segment;
    std::printf("%-8s %5.1f deg from qmt_hand_tuned.json\n", s.segment.c_str(), deg);
  }
}

TEST_F(BodyQmt, KneesArePhysiological) {
  ASSERT_EQ(angles_.status, 0) << angles_.output;
  const Csv c = read_csv(dir_ / "lower.csv");
  for (const char* side : {"r", "l"}) {
    const std::string k = std::string("knee_") + side;
    const auto& f = c.col(k + ".flexion");
    const auto [lo, hi] = std::minmax_element(f.begin(), f.end());
    EXPECT_GE(*lo, -15.0) << k;
    EXPECT_LE(*hi, 120.0) << k;
    const double sitting = mean_over(c, k + ".flexion", 15, 35);
    EXPECT_NEAR(sitting, 80.0, 15.0) << k;
    // Goal: within +-20 deg for at least 95 % of the walking samples.
    const double add = share_within(c, k + ".adduction", 20, kWalking);
    const double rot = share_within(c, k + ".internal_rotation", 20, kWalking);
    EXPECT_GE(add, 0.95) << k;
    EXPECT_GE(rot, 0.95) << k;
    // The range-of-motion check names nothing of the knees' flexion.
    EXPECT_EQ(angles_.output.find(k + ".flexion is outside"), std::string::npos) << angles_.output;
    std::printf(
        "%s: flexion %.1f..%.1f deg, sitting %.1f deg; walking within +-20 deg: adduction "
        "%.1f %%, rotation %.1f %%\n",
        k.c_str(), *lo, *hi, sitting, 100 * add, 100 * rot);
  }
}

TEST_F(BodyQmt, OneSwingPeakPerStrideLeftAndRightAlternating) {
  ASSERT_EQ(angles_.status, 0) << angles_.output;
  const Csv c = read_csv(dir_ / "lower.csv");
  std::vector<std::pair<double, char>> all;
  for (const char side : {'r', 'l'}) {
    std::size_t n = 0;
    for (const auto& [a, b] : std::vector<std::pair<double, double>>{{56, 75}, {76.5, 98.5}}) {
      const auto p = swing_peaks(c, std::string("knee_") + side + ".flexion", a, b);
      n += p.size();
      for (double t : p) all.emplace_back(t, side);
    }
    // 42-44 strides per leg (README); the first and last step of each bout
    // may not reach 40 deg.
    EXPECT_GE(n, 38u) << side;
    EXPECT_LE(n, 46u) << side;
    std::printf("knee_%c: %zu swing peaks\n", side, n);
  }
  std::sort(all.begin(), all.end());
  std::size_t alternating = 0;
  for (std::size_t i = 1; i < all.size(); ++i)
    if (all[i].second != all[i - 1].second) ++alternating;
  EXPECT_GE(static_cast<double>(alternating) / static_cast<double>(all.size() - 1), 0.95);
}

// OpenSense orientations (`mimu body sto`): per segment, per sample.
struct Sto {
  std::vector<std::string> names;
  std::vector<double> time_s;
  std::vector<std::vector<mimu::math::Quat<double>>> quats;  // [segment][sample]
  std::size_t find(const std::string& n) const {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return i;
    throw std::runtime_error("no column " + n);
  }
};

Sto read_sto(const fs::path& p) {
  Sto s;
  std::ifstream in(p);
  std::string line, cell;
  while (std::getline(in, line) && line != "endheader") {
  }
  std::getline(in, line);
  std::stringstream h(line);
  std::getline(h, cell, '\t');  // time
  while (std::getline(h, cell, '\t')) s.names.push_back(cell);
  s.quats.resize(s.names.size());
  while (std::getline(in, line)) {
    std::stringstream r(line);
    std::getline(r, cell, '\t');
    s.time_s.push_back(std::stod(cell));
    for (std::size_t i = 0; i < s.names.size() && std::getline(r, cell, '\t'); ++i) {
      double v[4];
      std::stringstream q(cell);
      std::string c;
      for (double& x : v) {
        std::getline(q, c, ',');
        x = std::stod(c);
      }
      s.quats[i].emplace_back(v[0], v[1], v[2], v[3]);
    }
  }
  return s;
}

// Sagittal tilt of a segment over [a, b) s against the quiet standing at
// 0.2-2 s: the angle of its long axis y from the standing one, positive when
// the long axis leans back (its proximal end behind: a thigh flexed forward,
// a pelvis tilted posteriorly). Heading-free: only the segment's own
// inclination and its standing anterior axis enter.
double sagittal_tilt_deg(const Sto& s, const std::string& segment, double a, double b) {
  const std::size_t i = s.find(segment);
  Eigen::Vector3d y0 = Eigen::Vector3d::Zero(), x0 = Eigen::Vector3d::Zero(),
                  y = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < s.time_s.size(); ++k) {
    const auto r = mimu::math::rotation_matrix<double>(s.quats[i][k]);
    if (s.time_s[k] >= 0.2 && s.time_s[k] < 2.0) {
      y0 += r.col(1);
      x0 += r.col(0);
    }
    if (s.time_s[k] >= a && s.time_s[k] < b) y += r.col(1);
  }
  y0.normalize();
  y.normalize();
  x0 = (x0 - x0.dot(y0) * y0).normalized();
  return std::atan2(-y.dot(x0), y.dot(y0)) * 180 / std::numbers::pi;
}

TEST_F(BodyQmt, HipsArePhysiological) {
  ASSERT_EQ(angles_.status, 0) << angles_.output;
  const Csv c = read_csv(dir_ / "lower.csv");
  // The same calibration's segment orientations, for the seated tilts.
  const CliResult sto =
      run("body sto " + file() + " --map " + kSource +
          "/config/body/qmt_lower_body.map.json --calibration " + (dir_ / "lower.json").string() +
          " -o " + (dir_ / "lower.sto").string());
  ASSERT_EQ(sto.status, 0) << sto.output;
  const Sto s = read_sto(dir_ / "lower.sto");
  const double pelvis_tilt = sagittal_tilt_deg(s, "pelvis_imu", 15, 35);
  for (const char* side : {"r", "l"}) {
    const std::string h = std::string("hip_") + side;
    const auto& f = c.col(h + ".flexion");
    const auto [lo, hi] = std::minmax_element(f.begin(), f.end());
    // Hip flexion: -30 (extension) .. 130 deg anatomically.
    EXPECT_GE(*lo, -30.0) << h;
    EXPECT_LE(*hi, 130.0) << h;
    // Seated, the hip flexion is the thigh's forward tilt less the pelvis's
    // backward one (the pelvis rolls back on the seat): the angle the
    // segments' own inclinations give, whatever their headings.
    const double sitting = mean_over(c, h + ".flexion", 15, 35);
    const double thigh_tilt = sagittal_tilt_deg(s, std::string("thigh_") + side + "_imu", 15, 35);
    EXPECT_GT(sitting, 40.0) << h;
    EXPECT_NEAR(sitting, thigh_tilt - pelvis_tilt, 3.0) << h;
    // Goal: ab/adduction and axial rotation within +-20 deg for at least
    // 95 % of the walking samples (in 6D the hips' headings are kept
    // together by the continuous free-joint correction, joint_heading.hpp).
    const double add = share_within(c, h + ".adduction", 20, kWalking);
    const double rot = share_within(c, h + ".internal_rotation", 20, kWalking);
    EXPECT_GE(add, 0.95) << h;
    EXPECT_GE(rot, 0.95) << h;
    std::printf(
        "%s: flexion %.1f..%.1f deg, sitting %.1f deg (thigh tilt %.1f - pelvis tilt %.1f); "
        "walking within +-20 deg: adduction %.1f %%, rotation %.1f %%\n",
        h.c_str(), *lo, *hi, sitting, thigh_tilt, pelvis_tilt, 100 * add, 100 * rot);
  }
}

// In 6D the hips have no kinematic heading constraint of a hinge: without
// the free-joint correction (--free-joint-tau 0) the pelvis-thigh heading
// rests on the static calibration at 0.2-2 s and drifts. A heading reset in
// the quiet standing before the walk (50-52 s) brings the hips' axial
// rotation back towards zero; the continuous correction (the default) does
// at least as well without needing the still spell.
TEST_F(BodyQmt, HeadingResetFromTheCommandLine) {
  ASSERT_EQ(angles_.status, 0) << angles_.output;
  const std::string csv = (dir_ / "reset.csv").string(), off = (dir_ / "off.csv").string();
  const std::string base = "body angles " + file() + " --map " + kSource +
                           "/config/body/qmt_lower_body.map.json --calibration " +
                           (dir_ / "lower.json").string() + " --free-joint-tau 0";
  CliResult r = run(base + " -o " + off);
  ASSERT_EQ(r.status, 0) << r.output;
  r = run(base + " --heading-reset 50:52 -o " + csv);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("heading reset over [50, 52] s"), std::string::npos) << r.output;
  const Csv before = read_csv(off), after = read_csv(csv), cont = read_csv(dir_ / "lower.csv");
  for (const char* h : {"hip_r", "hip_l"}) {
    const std::string ch = std::string(h) + ".internal_rotation";
    const double b = share_within(before, ch, 20, kWalking),
                 a = share_within(after, ch, 20, kWalking),
                 k = share_within(cont, ch, 20, kWalking);
    EXPECT_GT(a, b) << h;
    EXPECT_GE(k, a) << h;
    std::printf(
        "%s rotation within +-20 deg while walking: %.1f %% uncorrected, %.1f %% after the "
        "reset, %.1f %% with the continuous correction\n",
        h, 100 * b, 100 * a, 100 * k);
  }
  r = run(base + " --heading-reset 200:201 -o " + csv);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("heading reset window [200, 201] s: no samples"), std::string::npos)
      << r.output;
}

// The upper body on the recording's back, head and arm sensors: the same
// chain (static N-pose at 0.2-2 s with the arms hanging, the elbow axes from
// the arm swing of the walk, held perpendicular to the long axes), with the
// 6D heading corrections: the elbow's 2-DoF constraint (the upper arm's
// flexion axis perpendicular to the forearm's long axis) and the shoulders'
// arm swing turned into the thorax's sagittal plane (joint_heading.hpp).
// Plausible (anatomical ranges and the postures of the recording): elbow
// flexion within -10..150 deg over the whole recording and -10..40 while
// standing with the arms hanging (0.2-4 s); shoulder flexion within +-30 deg
// and abduction within +-20 deg for 95 % of walking samples (the arms swing
// by the sides). The standing figures hold by construction near the static
// window; the walking ones do not.
TEST_F(BodyQmt, UpperBodyOnTheArmSensors) {
  const std::string map = upper_body_map();
  const std::string cal = (dir_ / "upper_cal.json").string(), csv = (dir_ / "upper.csv").string();
  CliResult r = calibrate_upper_body(cal);
  ASSERT_EQ(r.status, 0) << r.output;
  std::printf("%s", r.output.c_str());
  EXPECT_NE(r.output.find("functional (elbow_r)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("functional (elbow_l)"), std::string::npos) << r.output;
  {
    // The frames against qmt's hand-tuned ones, printed: the forearms' differ
    // by about 90 deg about the long axis, the zero of pronation (qmt's
    // forearm x is the sensor's face normal, here the flexion axis from the
    // elbow's movement is z).
    const auto c = mimu::body::read_body_calibration(cal);
    const auto ref = hand_tuned_segments();
    for (const auto& s : c.segments) {
      const auto& q = ref.at(kQmtUpperBodyNames.at(s.segment)).at("q_segment2sensor");
      const mimu::math::Quat<double> qr(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                        q[3].get<double>());
      std::printf("%-12s %5.1f deg from qmt_hand_tuned.json\n", s.segment.c_str(),
                  mimu::math::quat_angle_between<double>(qr.normalized(), s.q_segment_in_sensor) *
                      180 / std::numbers::pi);
    }
  }
  r = run("body angles " + file() + map + " --calibration " + cal + " -o " + csv);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("joint heading correction shoulder_l"), std::string::npos) << r.output;
  std::printf("%s", r.output.c_str());
  // The right elbow's 186 deg while sitting down (5.5-8 s, where the arm's
  // sensors break the elbow's 2-DoF constraint by 13 deg RMS whatever the
  // calibration) is named with its time, not written out silently; the left
  // elbow stays within its range.
  {
    const auto w = r.output.find("warning: elbow_r.flexion is outside its plausible range");
    ASSERT_NE(w, std::string::npos) << r.output;
    double from = 0, to = 0;
    const auto first = r.output.find("(the first ", w);
    ASSERT_NE(first, std::string::npos) << r.output;
    ASSERT_EQ(std::sscanf(r.output.c_str() + first, "(the first %lf-%lf s", &from, &to), 2);
    EXPECT_GE(from, 5.0);
    EXPECT_LE(to, 8.5);
    EXPECT_EQ(r.output.find("elbow_l.flexion is outside"), std::string::npos) << r.output;
  }
  const Csv c = read_csv(csv);
  const std::vector<std::pair<double, double>> standing = {{0.2, 4.0}};
  for (const char* side : {"r", "l"}) {
    const std::string e = std::string("elbow_") + side, s = std::string("shoulder_") + side;
    const auto& f = c.col(e + ".flexion");
    const auto [lo, hi] = std::minmax_element(f.begin(), f.end());
    double jump = 0;  // largest change between samples (100 Hz)
    for (std::size_t k = 1; k < f.size(); ++k) jump = std::max(jump, std::abs(f[k] - f[k - 1]));
    const auto& sf = c.col(s + ".flexion");
    const auto [sflo, sfhi] = std::minmax_element(sf.begin(), sf.end());
    const auto& sa = c.col(s + ".abduction");
    const auto [salo, sahi] = std::minmax_element(sa.begin(), sa.end());
    const double e_stand = mean_over(c, e + ".flexion", 0.2, 4.0);
    const double e_sit = mean_over(c, e + ".flexion", 15, 35);
    const double e_walk_in = share_within(c, e + ".flexion", 40, kWalking);
    const double sf_walk = share_within(c, s + ".flexion", 30, kWalking);
    const double sa_walk = share_within(c, s + ".abduction", 20, kWalking);
    const double sr_walk = share_within(c, s + ".internal_rotation", 20, kWalking);
    std::printf(
        "%s: flexion %.1f..%.1f deg (largest step %.1f), standing %.1f, sitting %.1f, walking "
        "within 40 deg %.1f %%\n"
        "%s: flexion %.1f..%.1f, abduction %.1f..%.1f deg; walking within +-30 (flexion) %.1f "
        "%%, within +-20 (abduction) %.1f %%, (internal rotation) %.1f %%\n",
        e.c_str(), *lo, *hi, jump, e_stand, e_sit, 100 * e_walk_in, s.c_str(), *sflo, *sfhi, *salo,
        *sahi, 100 * sf_walk, 100 * sa_walk, 100 * sr_walk);
    // Reached: the standing elbows, a continuous elbow angle (flexion in
    // (-90, 270]: no jump through +-180 deg), the walking shoulders. Not
    // reached (README, printed above), nor with qmt's hand-tuned frames
    // (HandTunedArmFramesLeaveTheElbowRangeToo): the elbow range over the
    // whole recording (the right elbow reads up to about 186 deg while
    // sitting down, both read down to about -20 deg while walking).
    EXPECT_GE(e_stand, -10.0) << e;
    EXPECT_LE(e_stand, 40.0) << e;
    EXPECT_LT(jump, 30.0) << e;
    EXPECT_GE(sf_walk, 0.95) << s;
    EXPECT_GE(sa_walk, 0.95) << s;
  }
  // Without the shoulders' correction the arms' swing lies 55-75 deg off the
  // thorax's sagittal plane and the left abduction leaves +-20 deg.
  const std::string off = (dir_ / "upper_off.csv").string();
  r = run("body angles " + file() + map + " --calibration " + cal + " --arm-swing-tau 0 -o " + off);
  ASSERT_EQ(r.status, 0) << r.output;
  const Csv o = read_csv(off);
  const double uncorrected = share_within(o, "shoulder_l.abduction", 20, kWalking);
  std::printf("shoulder_l abduction within +-20 deg walking without --arm-swing-tau: %.1f %%\n",
              100 * uncorrected);
  EXPECT_LT(uncorrected, share_within(c, "shoulder_l.abduction", 20, kWalking));
  // The swing says nothing about the elbow: the arm below the shoulder turns
  // with the upper arm, so the elbow reads about what it reads without the
  // shoulders' correction (only its own constraint, about the vertical,
  // acts differently on the turned arm). Turning the upper arm alone put the
  // right elbow's walking minimum at -33.5 deg against -18.0.
  for (const char* side : {"r", "l"}) {
    const std::string e = std::string("elbow_") + side + ".flexion";
    auto walking_min = [&](const Csv& x) {
      const auto& t = x.col("time_s");
      const auto& f = x.col(e);
      double lo = 1e9;
      for (std::size_t k = 0; k < t.size(); ++k)
        for (const auto& [a, b] : kWalking)
          if (t[k] >= a && t[k] < b) lo = std::min(lo, f[k]);
      return lo;
    };
    const double with = walking_min(c), without = walking_min(o);
    std::printf("%s walking minimum %.1f deg (without --arm-swing-tau: %.1f)\n", e.c_str(), with,
                without);
    EXPECT_GE(with, without - 5.0) << e;
  }
}

// The elbow goal (-10..150 deg) against qmt's own hand-tuned arm frames and
// heading offsets, through mimu's angle code with no heading correction: the
// offsets apply to mimu's 6D orientations as they stand, since both filters
// start with the heading of the shortest rotation onto gravity (qmt's
// OriEstIMU from identity; measured here within 0.6 deg per node). The
// reference reads past 150 deg on the right elbow while sitting down and
// below -10 deg on both while walking, as the automatic calibration does: no
// sensor-to-segment frame reaches the goal on this recording.
TEST_F(BodyQmt, HandTunedArmFramesLeaveTheElbowRangeToo) {
  const std::string map = upper_body_map();
  const std::string cal = (dir_ / "hand_cal.json").string(), csv = (dir_ / "hand.csv").string();
  CliResult r = calibrate_upper_body(cal);
  ASSERT_EQ(r.status, 0) << r.output;
  {
    auto c = mimu::body::read_body_calibration(cal);
    const auto ref = hand_tuned_segments();
    for (auto& s : c.segments) {
      const auto& seg = ref.at(kQmtUpperBodyNames.at(s.segment));
      const auto& q = seg.at("q_segment2sensor");
      s.q_segment_in_sensor = mimu::math::Quat<double>(q[0].get<double>(), q[1].get<double>(),
                                                       q[2].get<double>(), q[3].get<double>())
                                  .normalized();
      s.heading_offset_rad = seg.at("heading_offset_deg").get<double>() * std::numbers::pi / 180;
      s.functional = false;
      s.frame_source = "nominal";
    }
    mimu::body::write_body_calibration(cal, c);
  }
  r = run("body angles " + file() + map + " --calibration " + cal + " --joint-heading off -o " +
          csv);
  ASSERT_EQ(r.status, 0) << r.output;
  const Csv c = read_csv(csv);
  const auto& t = c.col("time_s");
  for (const char* side : {"r", "l"}) {
    const std::string e = std::string("elbow_") + side;
    const auto& f = c.col(e + ".flexion");
    double sit_down = -1e9, walk_lo = 1e9;
    for (std::size_t k = 0; k < t.size(); ++k) {
      if (t[k] >= 5.5 && t[k] < 8.0) sit_down = std::max(sit_down, f[k]);
      for (const auto& [a, b] : kWalking)
        if (t[k] >= a && t[k] < b) walk_lo = std::min(walk_lo, f[k]);
    }
    const double stand = mean_over(c, e + ".flexion", 0.2, 4.0);
    const double sf_walk =
        share_within(c, std::string("shoulder_") + side + ".flexion", 30, kWalking);
    std::printf(
        "hand-tuned %s: standing %.1f deg, largest 5.5-8 s %.1f deg, smallest walking %.1f deg; "
        "shoulder flexion within +-30 deg walking %.1f %%\n",
        e.c_str(), stand, sit_down, walk_lo, 100 * sf_walk);
    // Where the reference is plausible (the standing elbow) it is applied right.
    EXPECT_GE(stand, -10.0) << e;
    EXPECT_LE(stand, 10.0) << e;
    EXPECT_LT(walk_lo, -10.0) << e;
    if (side[0] == 'r') {
      EXPECT_GT(sit_down, 150.0) << e;
    }
  }
}

// The simulator's soft-tissue wobble (sim/soft_tissue.hpp) carries the
// amplitudes of this recording: the rate about each leg sensor's standing
// vertical (its segment's long axis), above 3 Hz, while walking.
TEST_F(BodyQmt, SoftTissueVibrationIsWhatTheSimulatorUses) {
  const auto model = mimu::body::read_body_model(kSource + "/config/body/lower_body.json");
  const auto map = mimu::body::read_node_map(kSource + "/config/body/qmt_lower_body.map.json");
  const auto in = mimu::body::read_session(file(), mimu::body::apply_map(model, map), map);
  ASSERT_EQ(in.recordings.size(), 7u);
  for (std::size_t i = 0; i < 7; ++i) {
    const auto& r = in.recordings[i];
    Eigen::Vector3d up = Eigen::Vector3d::Zero(), bias = Eigen::Vector3d::Zero();
    for (std::size_t k = 20; k < 200; ++k) {  // 0.2-2 s, quiet standing
      up += r.acc[k];
      bias += r.gyr[k];
    }
    up.normalize();
    bias /= 180.0;
    std::vector<Eigen::Vector3d> axial;
    for (const auto& g : r.gyr) axial.emplace_back((g - bias).dot(up), 0, 0);
    const auto low = mimu::body::lowpass_zero_phase(axial, r.sampling_rate_hz, 3.0);
    double sum = 0;
    std::size_t n = 0;
    for (const auto& [a, b] : kWalking)
      for (auto k = static_cast<std::size_t>(a * 100); k < static_cast<std::size_t>(b * 100); ++k) {
        const double hi = axial[k].x() - low[k].x();
        sum += hi * hi;
        ++n;
      }
    const double rms = std::sqrt(sum / static_cast<double>(n)) * 180 / std::numbers::pi;
    const double sim = mimu::sim::qmt_soft_tissue_rms_dps()[i];
    std::printf("%-8s %6.1f deg/s RMS above 3 Hz about the long axis (simulator: %.0f)\n",
                model.segments[i].name.c_str(), rms, sim);
    EXPECT_NEAR(rms, sim, 0.05 * sim + 2.0) << model.segments[i].name;
  }
}

TEST_F(BodyQmt, BadInputIsNamed) {
  const std::string map = " --map " + kSource + "/config/body/qmt_lower_body.map.json";
  const std::string out = " -o " + (dir_ / "bad.json").string();
  // Standing up is not a rest.
  CliResult r = run("body calibrate " + file() + map + " --static 39:41" + out);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("is not a rest at node"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("gyro RMS"), std::string::npos) << r.output;
  // Without the map the model's node names are not in the file.
  r = run("body calibrate " + file() + " --static 0.2:2" + out);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("no node 'pelvis' (segment 'pelvis')"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("upper_leg_right"), std::string::npos) << r.output;
  // A map naming a node the model does not have.
  r = run("body calibrate " + file() + " --map elbow_r=forearm_right --static 0.2:2" + out);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("'elbow_r' is not a node of the model 'lower_body'"), std::string::npos)
      << r.output;
  // A map to a node the file does not have.
  r = run("body calibrate " + file() + " --map pelvis=sacrum --static 0.2:2" + out);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("no node 'sacrum' (segment 'pelvis')"), std::string::npos) << r.output;
  // A calibration of another model.
  const std::string up = (dir_ / "upper.json").string();
  {
    std::ifstream lower(dir_ / "lower.json");
    auto j = nlohmann::json::parse(lower);
    j["model"] = "upper_body";
    std::ofstream(up) << j.dump();
  }
  r = run("body angles " + file() + map + " --calibration " + up + " -o " +
          (dir_ / "x.csv").string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("calibration of 'upper_body', not of the model 'lower_body'"),
            std::string::npos)
      << r.output;
  // A calibration of this model's name whose segments sit on other nodes.
  const std::string other = (dir_ / "other.json").string();
  {
    std::ifstream lower(dir_ / "lower.json");
    auto j = nlohmann::json::parse(lower);
    j["segments"][2]["node"] = "knee_sensor";
    std::ofstream(other) << j.dump();
  }
  r = run("body angles " + file() + map + " --calibration " + other + " -o " +
          (dir_ / "x.csv").string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("field 'segments[2]': 'shank_r' on node 'knee_sensor'"),
            std::string::npos)
      << r.output;
}

}  // namespace

}  // namespace body_qmt_test
