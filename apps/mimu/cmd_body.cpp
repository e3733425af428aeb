// mimu body: sensor-to-segment calibration, joint angles and BVH of a
// multi-node session, and the joint-angle evaluation on simulated gait
// (docs/body.md).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>

#include "commands.hpp"
#include "mimu/body/bvh.hpp"
#include "mimu/body/joint_heading.hpp"
#include "mimu/body/range_of_motion.hpp"
#include "mimu/body/recording_store.hpp"
#include "mimu/body/session_files.hpp"
#include "mimu/body/sim_eval.hpp"
#include "mimu/body/stance_tilt.hpp"
#include "mimu/io/opensense.hpp"
#include "mimu/plot/plot.hpp"

namespace mimu::cli {
namespace {

namespace fs = std::filesystem;

std::string default_model() {
  return (fs::path(MIMU_BODY_MODEL_DIR) / "lower_body.json").string();
}

body::TimeWindow parse_window(const std::string& s, const char* option) {
  const auto colon = s.find(':');
  try {
    if (colon != std::string::npos) {
      std::size_t used = 0;
      const body::TimeWindow w{std::stod(s.substr(0, colon), &used),
                               std::stod(s.substr(colon + 1))};
      if (w.to_s > w.from_s) return w;
    }
  } catch (const std::exception&) {
  }
  throw std::runtime_error(
      fmt::format("{} '{}': expected FROM:TO in seconds, FROM < TO", option, s));
}

struct SessionArgs {
  std::string input, output, model = default_model(), calibration, filter = "robust";
  std::string static_window = "0.5:2.8", functional_window, map, heading_reset;
  std::string joint_heading = "auto";
  std::string stance_tilt = "auto";
  bool store = false, no_mag = false, foot_stance = false;
  int decimate = 1;
  double axis_cutoff_hz = body::CalibrationOptions{}.lowpass_hz;
  double free_joint_tau_s = body::JointHeadingOptions{}.free_joint_time_constant_s;
  double arm_swing_tau_s = body::JointHeadingOptions{}.arm_swing_time_constant_s;
  double axial_lowpass_hz = body::kDefaultAxialLowpassHz;
  double stance_tilt_tau_s = body::StanceTiltOptions{}.time_constant_s;
};

struct Session {
  body::BodyModel model;
  body::SessionInput input;
  std::vector<body::NodeSeries> nodes;
  std::string fusion;  // "6D" or "9D"
};

Session load_session(const SessionArgs& a) {
  Session s;
  s.model = body::read_body_model(a.model);
  body::NodeMap map;
  if (!a.map.empty()) map = body::read_node_map(a.map, &s.model);
  s.model = body::apply_map(s.model, map);
  s.input = body::read_session(a.input, s.model, map);
  eval::RunOptions ro;
  ro.filter = a.filter;
  ro.use_magnetometer = !a.no_mag && s.input.has_magnetometer;
  s.fusion = ro.use_magnetometer ? "9D" : "6D";
  fmt::print("{}: {}, {} nodes for the model '{}'; {} ({})\n", a.input,
             body::layout_name(s.input.layout), s.model.segments.size(), s.model.name, s.fusion,
             ro.use_magnetometer ? "gyroscope, accelerometer and magnetometer"
             : a.no_mag          ? "--no-mag: gyroscope and accelerometer only"
                        : "the recording has no magnetometer: gyroscope and accelerometer only");
  s.nodes = body::fuse_session(s.input, s.model, ro, a.foot_stance);
  return s;
}

// The calibration given with --calibration, else the one stored in the
// recording.
body::BodyCalibration session_calibration(const SessionArgs& a, const Session& s) {
  std::optional<body::BodyCalibration> cal;
  std::string from = a.calibration;
  if (!a.calibration.empty()) {
    cal = body::read_body_calibration(a.calibration, &s.model);
  } else {
    from = s.input.files.front();
    cal = body::load_calibration(from, &s.model);
  }
  if (!cal)
    throw std::runtime_error(fmt::format(
        "{}: no body calibration stored; run `mimu body calibrate` or pass --calibration", from));
  if (!cal->fusion.empty() && cal->fusion != s.fusion)
    throw std::runtime_error(fmt::format(
        "{}: calibration made in {}, this run is {}: its per-node heading offsets belong to the "
        "other filter setting (calibrate again, or {} --no-mag)",
        from, cal->fusion, s.fusion, s.fusion == "9D" ? "add" : "drop"));
  return *cal;
}

// Segment orientations, the kinematic heading correction (6D by default) and
// a heading reset, as the options ask.
body::SegmentOrientationTable session_segments(const SessionArgs& a, const Session& s,
                                               const body::BodyCalibration& cal) {
  const auto nodes = body::match_nodes(s.model, s.nodes);
  auto seg = body::segment_orientations(s.model, cal, nodes);
  if (!a.heading_reset.empty()) {
    const auto w = parse_window(a.heading_reset, "--heading-reset");
    body::reset_headings_at(seg, w.from_s, w.to_s);
    fmt::print("heading reset over [{:g}, {:g}] s: every segment takes the {}'s heading\n",
               w.from_s, w.to_s, s.model.segments.front().name);
  }
  const bool correct = a.joint_heading == "on" || (a.joint_heading == "auto" && s.fusion == "6D");
  if (correct) {
    body::JointHeadingOptions jo;
    jo.free_joint_time_constant_s = a.free_joint_tau_s;
    jo.arm_swing_time_constant_s = a.arm_swing_tau_s;
    const auto rep = body::correct_joint_headings(s.model, seg, jo);
    for (std::size_t j = 0; j < rep.joints.size(); ++j)
      fmt::print("joint heading correction {:<10} final {:+.1f} deg, largest {:.1f} deg\n",
                 rep.joints[j], rep.final_deg[j], rep.max_abs_deg[j]);
  }
  if (body::stance_tilt_applies(body::parse_stance_tilt_mode(a.stance_tilt), a.filter)) {
    body::StanceTiltOptions to;
    to.time_constant_s = a.stance_tilt_tau_s;
    const auto rep = body::correct_stance_tilt(s.model, cal, nodes, seg, to);
    if (!rep.feet.empty()) {
      std::vector<std::string> shares;
      for (std::size_t j = 0; j < rep.feet.size(); ++j)
        shares.push_back(fmt::format("{} {:.0f}%", rep.feet[j], 100 * rep.stance_share[j]));
      fmt::print(
          "stance tilt correction on {} segments (stance: {}): RMS {:.2f} deg, largest {:.2f} "
          "deg\n",
          rep.segments, fmt::join(shares, ", "), rep.rms_deg, rep.max_deg);
    }
  }
  body::lowpass_axial_segments(s.model, seg, a.axial_lowpass_hz);
  return seg;
}

// Every joint channel outside the human range of motion, named on stderr:
// the file is still written, since the rest of it holds.
void warn_implausible_angles(const body::BodyModel& model, const body::JointAngleTable& angles) {
  for (const auto& v : body::check_range_of_motion(model, angles))
    fmt::print(stderr, "warning: {}\n", body::describe(v));
}

void run_calibrate(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto nodes = body::match_nodes(s.model, s.nodes);
  body::CalibrationOptions copt;
  copt.common_heading = s.fusion == "9D";
  copt.lowpass_hz = a.axis_cutoff_hz;
  body::BodyCalibration cal =
      body::calibrate_static(s.model, nodes, parse_window(a.static_window, "--static"), copt);
  if (!a.functional_window.empty())
    body::calibrate_functional(s.model, nodes, parse_window(a.functional_window, "--functional"),
                               cal, copt);
  body::require_complete(cal);
  cal.fusion = s.fusion;
  for (const auto& w : cal.warnings) fmt::print(stderr, "warning: {}\n", w);
  body::write_body_calibration(a.output, cal);
  if (a.store)
    for (const auto& f : s.input.store_targets()) body::store_calibration(f, cal);
  for (const auto& seg : cal.segments)
    fmt::print("{:<12} node {:<16} {}{}\n", seg.segment, seg.node, seg.frame_source,
               seg.functional && seg.functional_rate_dps > 0
                   ? fmt::format(" (flexion {:.0f} deg/s, hinge fit {:.2f}, axis {:.0f} "
                                 "deg from the long axis)",
                                 seg.functional_rate_dps, seg.functional_share, seg.axis_angle_deg)
                   : "");
  fmt::print("{} ({}, {}){}\n", a.output, cal.method, cal.fusion,
             a.store ? ", stored in the recording" : "");
}

void run_angles(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto cal = session_calibration(a, s);
  const auto seg = session_segments(a, s, cal);
  const auto table = body::joint_angle_table(s.model, seg);
  body::write_joint_angles_csv(a.output, table);
  warn_implausible_angles(s.model, table);
  fmt::print("{}: {} channels x {} samples\n", a.output, table.channels.size(),
             table.time_s.size());
}

void run_bvh(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto cal = session_calibration(a, s);
  const auto seg = session_segments(a, s, cal);
  body::write_bvh(a.output, s.model, seg, a.decimate);
  warn_implausible_angles(s.model, body::joint_angle_table(s.model, seg));
  fmt::print("{}: {} joints, {} frames at {:g} Hz\n", a.output, s.model.segments.size(),
             (seg.size() + static_cast<std::size_t>(a.decimate) - 1) /
                 static_cast<std::size_t>(a.decimate),
             seg.rate_hz / a.decimate);
}

// OpenSim OpenSense orientations, one `<segment>_imu` column per segment of
// the model (io/opensense.hpp): the segment frames after the sensor-to-segment
// calibration, so that OpenSense's IMU placer sees each segment's own frame.
void run_sto(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto cal = session_calibration(a, s);
  const auto seg = session_segments(a, s, cal);
  io::OrientationTable t;
  t.rate_hz = seg.rate_hz;
  t.time_s = seg.time_s;
  t.names = seg.names;
  t.quats = seg.quats;
  io::write_opensense_sto(a.output, t);
  warn_implausible_angles(s.model, body::joint_angle_table(s.model, seg));
  fmt::print("{}: {} segments ({}), {} rows at {:g} Hz\n", a.output, t.names.size(),
             fmt::join(t.names, ", "), t.time_s.size(), t.rate_hz);
}

struct EvalArgs {
  std::string scenario = "walking", model = default_model(), plot;
  std::vector<std::string> filters = {"robust", "ekf2"};
  std::uint64_t seed = 1;
  double rate_hz = 1000, walk_s = 20, mount_offset_deg = 20, wobble = 0, path_radius_m = 0;
  double axial_lowpass_hz = body::kDefaultAxialLowpassHz;
  bool functional_only = false, no_functional_phase = false, no_mag = false, mount_random = false;
  bool foot_stance = false;
  std::string stance_tilt = "auto";
  double stance_tilt_tau_s = body::StanceTiltOptions{}.time_constant_s;
};

void plot_session(const std::string& path, const body::SimSession& s,
                  const body::SessionEvaluation& st, const body::SessionEvaluation& fn,
                  const std::string& title) {
  plot::Figure fig;
  fig.title = title;
  const double t0 = s.full_gait_s, t1 = std::min(s.duration_s, s.full_gait_s + 5.0);
  plot::Panel diff;
  diff.title = "Estimate - truth";
  diff.xlabel = "time (s)";
  diff.ylabel = "error (deg)";
  for (const char* ch : {"hip_r.flexion", "knee_r.flexion"}) {
    const std::string what = std::string(ch) == "hip_r.flexion" ? "hip" : "knee";
    plot::Panel p;
    p.title = "Right " + what + " flexion";
    p.xlabel = "time (s)";
    p.ylabel = "angle (deg)";
    const int ci = fn.estimate.find(ch);
    auto series = [&](const body::JointAngleTable& t, const char* label, const char* color,
                      bool dashed) {
      plot::Series sr;
      sr.label = label;
      sr.color = color;
      sr.dashed = dashed;
      for (std::size_t k = 0; k < t.time_s.size(); ++k) {
        if (t.time_s[k] < t0 || t.time_s[k] > t1) continue;
        sr.x.push_back(t.time_s[k]);
        sr.y.push_back(t.values[static_cast<std::size_t>(ci)][k]);
      }
      p.series.push_back(std::move(sr));
    };
    series(fn.truth, "truth", "#000000", false);
    series(st.estimate, "static calibration", "#d62728", true);
    series(fn.estimate, "static + functional", "#1f77b4", false);
    fig.panels.push_back(std::move(p));
    for (const auto* ev : {&st, &fn}) {
      plot::Series sr;
      sr.label = what + (ev == &st ? ", static" : ", static + functional");
      sr.color =
          what == "hip" ? (ev == &st ? "#ff7f0e" : "#2ca02c") : (ev == &st ? "#d62728" : "#1f77b4");
      sr.dashed = ev == &st;
      for (std::size_t k = 0; k < ev->estimate.time_s.size(); ++k) {
        if (ev->estimate.time_s[k] < t0 || ev->estimate.time_s[k] > t1) continue;
        sr.x.push_back(ev->estimate.time_s[k]);
        sr.y.push_back(std::remainder(ev->estimate.values[static_cast<std::size_t>(ci)][k] -
                                          ev->truth.values[static_cast<std::size_t>(ci)][k],
                                      360.0));
      }
      diff.series.push_back(std::move(sr));
    }
  }
  fig.panels.push_back(std::move(diff));
  plot::write_figure(fig, path);
}

void run_eval(const EvalArgs& a) {
  const body::BodyModel model = body::read_body_model(a.model);
  fmt::print(
      "{} (seed {}, {:g} Hz, mounts {}, {} functional phase, soft-tissue "
      "wobble x {:g}, {}): joint-angle RMSE over {:g} s of full gait, deg\n",
      a.scenario, a.seed, a.rate_hz,
      a.mount_random ? std::string("uniformly random, no nominal axes")
                     : fmt::format("{:g}-{:g} deg off", a.mount_offset_deg / 2, a.mount_offset_deg),
      a.no_functional_phase ? "no" : "with", a.wobble,
      std::string(a.no_mag ? "6D, joint heading correction" : "9D") + ", stance tilt " +
          a.stance_tilt,
      a.walk_s);
  const char* channels[] = {"hip_r.flexion",       "hip_l.flexion",   "knee_r.flexion",
                            "knee_l.flexion",      "hip_r.adduction", "hip_r.internal_rotation",
                            "ankle_r.dorsiflexion"};
  fmt::print("{:<8} {:<18}", "filter", "calibration");
  for (const char* c : channels) fmt::print(" {:>10}", std::string(c).substr(0, 10));
  fmt::print(" {:>10}\n", "mount err");
  if (a.filters.empty()) throw std::runtime_error("--filter: give at least one filter");
  body::SimSessionOptions o;
  o.scenario = a.scenario;
  o.seed = a.seed;
  o.rate_hz = a.rate_hz;
  o.walk_s = a.walk_s;
  o.mount_offset_deg = a.mount_offset_deg;
  o.path_radius_m = a.path_radius_m;
  o.mount_random = a.mount_random;
  o.functional_phase = !a.no_functional_phase;
  o.soft_tissue_scale = a.wobble;
  o.use_magnetometer = !a.no_mag;
  o.foot_stance_update = a.foot_stance;
  o.filter = a.filters.front();
  body::SimSession s = body::simulate_session(model, o);
  for (const auto& f : a.filters) {
    if (f != a.filters.front()) body::refuse_session(s, f, !a.no_mag, a.foot_stance);
    std::vector<body::SessionEvaluation> evs;
    body::StanceTiltOptions to;
    to.time_constant_s = a.stance_tilt_tau_s;
    for (bool functional : {false, true}) {
      if (a.functional_only && !functional) continue;
      evs.push_back(body::evaluate_session(s, functional, a.axial_lowpass_hz,
                                           body::parse_stance_tilt_mode(a.stance_tilt), to));
      const auto& ev = evs.back();
      fmt::print("{:<8} {:<18}", f, ev.calibration.method);
      for (const char* c : channels) fmt::print(" {:>10.2f}", ev.find(c)->rmse_deg);
      double worst = 0;
      for (double m : ev.mount_error_deg) worst = std::max(worst, m);
      fmt::print(" {:>10.2f}\n", worst);
    }
    fmt::print("{:<8} segment orientation RMSE (static + functional), deg:", f);
    for (std::size_t i = 0; i < evs.back().segment_error_deg.size(); ++i)
      fmt::print(" {} {:.2f}", model.segments[i].name, evs.back().segment_error_deg[i]);
    fmt::print("\n");
    fmt::print("{:<8} every channel (static + functional), deg:", f);
    for (const auto& e : evs.back().errors) fmt::print(" {} {:.2f}", e.channel, e.rmse_deg);
    fmt::print("\n");
    fmt::print("{:<8} mount error (static + functional), deg:", f);
    for (std::size_t i = 0; i < evs.back().mount_error_deg.size(); ++i)
      fmt::print(" {} {:.2f}", model.segments[i].name, evs.back().mount_error_deg[i]);
    fmt::print("\n");
    if (!a.plot.empty() && f == a.filters.front() && evs.size() == 2) {
      plot_session(
          a.plot, s, evs[0], evs[1],
          fmt::format("{} ({} filter, seed {}): joint angles vs truth", a.scenario, f, a.seed));
      fmt::print("figure: {}\n", a.plot);
    }
  }
  fmt::print("(mount err: largest angle between estimated and true sensor-to-segment rotation)\n");
}

constexpr const char* kTimeNote =
    "Times are seconds on the recording's own clock (its time_s, time_ns / 1e9, or sample / rate "
    "from 0; a hub recording counts from its first tick).";

void add_session_options(CLI::App* c, SessionArgs& a) {
  c->add_option("input", a.input,
                "Recording: a multi-node HDF5 file (one group per node, e.g. qmt's "
                "full_body_walk.hdf5), a hub recording, the base path of per-node files "
                "(walk.hdf5 for walk_<node>.hdf5) or a folder of <node>.hdf5")
      ->required();
  c->add_option("--model", a.model, "Body model JSON")->capture_default_str();
  c->add_option("--map", a.map,
                "Node names: a map JSON (config/body/qmt_lower_body.map.json) or "
                "MODEL_NODE=FILE_NODE,... (docs/body.md)");
  c->add_option("--filter", a.filter, "Orientation filter fusing each node")->capture_default_str();
  c->add_flag("--no-mag", a.no_mag,
              "Fuse without the magnetometer (6D); a recording without one is 6D anyway");
  c->add_flag("--foot-stance", a.foot_stance,
              "Fuse the feet with the robust filter's stance-phase gravity update (the still foot "
              "levels itself; the foot's orientation in running, not the ankle angles: "
              "docs/experiments.md)");
}

constexpr const char* kStanceTiltHelp =
    "Chain-wide tilt correction from the feet's stances: while a foot stands, its "
    "accelerometer's gravity levels every segment of its chain together, joint angles "
    "unchanged (docs/body.md): on, off, auto (on with the robust filter)";
constexpr const char* kStanceTiltTauHelp =
    "Time constant of the stance tilt correction, s of stance (held between stances)";

void add_stance_tilt_options(CLI::App* c, std::string& mode, double& tau) {
  c->add_option("--stance-tilt", mode, kStanceTiltHelp)
      ->check(CLI::IsMember({"on", "off", "auto"}))
      ->capture_default_str();
  c->add_option("--stance-tilt-tau", tau, kStanceTiltTauHelp)
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

void add_output_options(CLI::App* c, SessionArgs& a) {
  c->add_option("--calibration", a.calibration,
                "Body calibration JSON (default: the one stored in the recording)");
  c->add_option("--heading-reset", a.heading_reset,
                "Heading reset over FROM:TO seconds (subject standing, facing forward): every "
                "segment takes the root segment's heading");
  c->add_option("--joint-heading", a.joint_heading,
                "Continuous heading correction from the knee, ankle and elbow axes: on, off, "
                "auto (on in 6D)")
      ->check(CLI::IsMember({"on", "off", "auto"}))
      ->capture_default_str();
  c->add_option("--free-joint-tau", a.free_joint_tau_s,
                "Time constant of the heading correction at the hips, s (their mean axial "
                "rotation kept at its static value; 0: off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  c->add_option("--arm-swing-tau", a.arm_swing_tau_s,
                "Time constant of the heading correction at the shoulders, s (the arm's swing "
                "turned into the thorax's sagittal plane while it swings; 0: off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  c->add_option("--axial-lowpass", a.axial_lowpass_hz,
                "Zero-phase low-pass of each joint's axial rotation (internal_rotation, "
                "pronation, axial_rotation), Hz, turning the segments about their long axes: "
                "the soft tissue turns strapped sensors at 8-20 Hz, the joints' axial rotation "
                "in gait lies below 6 Hz; offline only; 0: off")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  add_stance_tilt_options(c, a.stance_tilt, a.stance_tilt_tau_s);
}

}  // namespace

void add_body_command(CLI::App& app) {
  CLI::App* body = app.add_subcommand(
      "body", "Body tracking: sensor-to-segment calibration, joint angles, BVH (docs/body.md)");
  body->require_subcommand(1);

  auto ca = std::make_shared<SessionArgs>();
  CLI::App* cal = body->add_subcommand(
      "calibrate", "Static (N-pose) and optional functional sensor-to-segment calibration");
  add_session_options(cal, *ca);
  cal->add_option("-o,--output", ca->output, "Calibration JSON to write")->required();
  cal->add_option("--static", ca->static_window,
                  std::string("Static N-pose window FROM:TO, seconds; it must be a rest "
                              "(checked). ") +
                      kTimeNote)
      ->capture_default_str();
  cal->add_option("--functional", ca->functional_window,
                  "Functional window FROM:TO, seconds: knee, ankle and elbow flexion (walking, "
                  "squats, knee or elbow bends) for the joint axes (Seel et al. 2012)");
  cal->add_option("--axis-cutoff", ca->axis_cutoff_hz,
                  "Low-pass cut-off for the joint-axis fit, Hz (below the soft-tissue vibration)")
      ->capture_default_str();
  cal->add_flag("--store", ca->store,
                "Also store the calibration in every node file (attribute body_calibration_json)");
  cal->callback([ca] { run_calibrate(*ca); });

  auto aa = std::make_shared<SessionArgs>();
  CLI::App* ang = body->add_subcommand("angles", "Joint angles (ISB) of every sample, as CSV");
  add_session_options(ang, *aa);
  add_output_options(ang, *aa);
  ang->add_option("-o,--output", aa->output, "CSV to write")->required();
  ang->callback([aa] { run_angles(*aa); });

  auto ba = std::make_shared<SessionArgs>();
  CLI::App* bvh = body->add_subcommand("bvh", "BVH animation (Blender opens it)");
  add_session_options(bvh, *ba);
  add_output_options(bvh, *ba);
  bvh->add_option("-o,--output", ba->output, "BVH file to write")->required();
  bvh->add_option("--decimate", ba->decimate, "Write every N-th sample")
      ->check(CLI::PositiveNumber);
  bvh->callback([ba] { run_bvh(*ba); });

  auto sa = std::make_shared<SessionArgs>();
  CLI::App* sto = body->add_subcommand(
      "sto", "OpenSim OpenSense orientations (.sto), one <segment>_imu column per segment");
  add_session_options(sto, *sa);
  add_output_options(sto, *sa);
  sto->add_option("-o,--output", sa->output, ".sto file to write")->required();
  sto->callback([sa] { run_sto(*sa); });

  auto ea = std::make_shared<EvalArgs>();
  CLI::App* ev = body->add_subcommand(
      "eval", "Joint-angle RMSE against truth on simulated walking or running");
  ev->add_option("scenario", ea->scenario, "walking or running")
      ->check(CLI::IsMember({"walking", "running"}))
      ->capture_default_str();
  ev->add_option("--model", ea->model, "Body model JSON")->capture_default_str();
  ev->add_option("--filter", ea->filters, "Filters to run (repeatable)")->capture_default_str();
  ev->add_option("--seed", ea->seed, "Simulation seed")->capture_default_str();
  ev->add_option("--rate", ea->rate_hz, "Node rate, Hz")->capture_default_str();
  ev->add_option("--walk", ea->walk_s, "Seconds of full gait scored")->capture_default_str();
  ev->add_option("--mount-offset", ea->mount_offset_deg,
                 "Mounting error of each node, deg (random axis, 0.5-1 x this)")
      ->capture_default_str();
  ev->add_option("--path-radius", ea->path_radius_m,
                 "Radius of the walkway, m (0: the scenario's 8 m circle; 1000: nearly straight)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  ev->add_flag("--mount-random", ea->mount_random,
               "Strap every node at a uniformly random orientation on its segment (no nominal "
               "axes known: the model's node_axes are dropped)");
  ev->add_option("--wobble", ea->wobble,
                 "Soft-tissue wobble about each segment's long axis, 8-20 Hz: x the RMS rates "
                 "measured on a real person (1: like the qmt recording)")
      ->check(CLI::Range(0.0, 3.0))
      ->capture_default_str();
  ev->add_flag("--no-mag", ea->no_mag,
               "6D: fuse without the magnetometer, headings corrected from the joint axes");
  ev->add_flag("--foot-stance", ea->foot_stance,
               "Fuse the feet with the robust filter's stance-phase gravity update (the still foot "
               "levels itself; the foot's orientation in running, not the ankle angles: "
               "docs/experiments.md)");
  add_stance_tilt_options(ev, ea->stance_tilt, ea->stance_tilt_tau_s);
  ev->add_flag("--functional", ea->functional_only,
               "Only the static + functional calibration (default: both)");
  ev->add_flag("--no-functional-phase", ea->no_functional_phase,
               "No hip swings and squats before the gait: the functional calibration uses the "
               "first 10 s of gait");
  ev->add_option("--axial-lowpass", ea->axial_lowpass_hz,
                 "Zero-phase low-pass of the estimated axial rotations, Hz (the soft tissue's "
                 "8-20 Hz turning of the sensors; 0: off, as the live hub)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  ev->add_option("--plot", ea->plot, "Hip and knee flexion vs truth figure (.png or .svg)");
  ev->callback([ea] { run_eval(*ea); });
}

}  // namespace mimu::cli
