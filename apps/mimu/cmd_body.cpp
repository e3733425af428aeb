// mimu body: sensor-to-segment calibration, joint angles and BVH of a
// multi-node session, and the joint-angle evaluation on simulated gait
// (docs/body.md).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "commands.hpp"
#include "mimu/body/bvh.hpp"
#include "mimu/body/recording_store.hpp"
#include "mimu/body/session_files.hpp"
#include "mimu/body/sim_eval.hpp"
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
  std::string static_window = "0.5:2.8", functional_window;
  bool store = false, no_mag = false;
  int decimate = 1;
};

struct Session {
  body::BodyModel model;
  std::vector<std::string> files;
  std::vector<body::NodeSeries> nodes;
};

Session load_session(const SessionArgs& a) {
  Session s;
  s.model = body::read_body_model(a.model);
  s.files = body::node_files(a.input, s.model);
  eval::RunOptions ro;
  ro.filter = a.filter;
  ro.use_magnetometer = !a.no_mag;
  s.nodes = body::fuse_session(s.files, s.model, ro);
  return s;
}

// The calibration given with --calibration, else the one stored in the first
// node's file.
body::BodyCalibration session_calibration(const SessionArgs& a, const Session& s) {
  if (!a.calibration.empty()) return body::read_body_calibration(a.calibration, &s.model);
  if (auto c = body::load_calibration(s.files.front(), &s.model)) return *c;
  throw std::runtime_error(
      fmt::format("{}: no body calibration stored; run `mimu body calibrate` or pass --calibration",
                  s.files.front()));
}

void run_calibrate(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto nodes = body::match_nodes(s.model, s.nodes);
  body::BodyCalibration cal =
      body::calibrate_static(s.model, nodes, parse_window(a.static_window, "--static"));
  if (!a.functional_window.empty())
    body::calibrate_functional(s.model, nodes, parse_window(a.functional_window, "--functional"),
                               cal);
  body::write_body_calibration(a.output, cal);
  if (a.store)
    for (const auto& f : s.files) body::store_calibration(f, cal);
  for (const auto& seg : cal.segments)
    fmt::print("{:<12} node {:<12} {}{}\n", seg.segment, seg.node,
               seg.functional ? "static+functional" : "static",
               seg.functional ? fmt::format(" (hinge share {:.3f}, {:.0f} deg/s)",
                                            seg.functional_share, seg.functional_rate_dps)
                              : "");
  fmt::print("{} ({}){}\n", a.output, cal.method, a.store ? ", stored in every node file" : "");
}

void run_angles(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto cal = session_calibration(a, s);
  const auto seg = body::segment_orientations(s.model, cal, body::match_nodes(s.model, s.nodes));
  const auto table = body::joint_angle_table(s.model, seg);
  body::write_joint_angles_csv(a.output, table);
  fmt::print("{}: {} channels x {} samples\n", a.output, table.channels.size(),
             table.time_s.size());
}

void run_bvh(const SessionArgs& a) {
  const Session s = load_session(a);
  const auto cal = session_calibration(a, s);
  const auto seg = body::segment_orientations(s.model, cal, body::match_nodes(s.model, s.nodes));
  body::write_bvh(a.output, s.model, seg, a.decimate);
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
  const auto seg = body::segment_orientations(s.model, cal, body::match_nodes(s.model, s.nodes));
  io::OrientationTable t;
  t.rate_hz = seg.rate_hz;
  t.time_s = seg.time_s;
  t.names = seg.names;
  t.quats = seg.quats;
  io::write_opensense_sto(a.output, t);
  fmt::print("{}: {} segments ({}), {} rows at {:g} Hz\n", a.output, t.names.size(),
             fmt::join(t.names, ", "), t.time_s.size(), t.rate_hz);
}

struct EvalArgs {
  std::string scenario = "walking", model = default_model(), plot;
  std::vector<std::string> filters = {"robust", "ekf2"};
  std::uint64_t seed = 1;
  double rate_hz = 1000, walk_s = 20, mount_offset_deg = 20;
  bool functional_only = false, no_functional_phase = false;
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
      "{} (seed {}, {:g} Hz, mounts {:g}-{:g} deg off, {} functional phase): joint-angle "
      "RMSE over {:g} s of full gait, deg\n",
      a.scenario, a.seed, a.rate_hz, a.mount_offset_deg / 2, a.mount_offset_deg,
      a.no_functional_phase ? "no" : "with", a.walk_s);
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
  o.functional_phase = !a.no_functional_phase;
  o.filter = a.filters.front();
  body::SimSession s = body::simulate_session(model, o);
  for (const auto& f : a.filters) {
    if (f != a.filters.front()) body::refuse_session(s, f);
    std::vector<body::SessionEvaluation> evs;
    for (bool functional : {false, true}) {
      if (a.functional_only && !functional) continue;
      evs.push_back(body::evaluate_session(s, functional));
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
    if (!a.plot.empty() && f == a.filters.front() && evs.size() == 2) {
      plot_session(
          a.plot, s, evs[0], evs[1],
          fmt::format("{} ({} filter, seed {}): joint angles vs truth", a.scenario, f, a.seed));
      fmt::print("figure: {}\n", a.plot);
    }
  }
  fmt::print("(mount err: largest angle between estimated and true sensor-to-segment rotation)\n");
}

void add_session_options(CLI::App* c, SessionArgs& a) {
  c->add_option("input", a.input,
                "Session: base path of the node files (walk.hdf5 for walk_<node>.hdf5) or a "
                "folder of <node>.hdf5")
      ->required();
  c->add_option("--model", a.model, "Body model JSON")->capture_default_str();
  c->add_option("--filter", a.filter, "Orientation filter fusing each node")->capture_default_str();
  c->add_flag("--no-mag", a.no_mag, "Fuse without the magnetometer (6D)");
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
  cal->add_option("--static", ca->static_window, "Static N-pose window FROM:TO, seconds")
      ->capture_default_str();
  cal->add_option("--functional", ca->functional_window,
                  "Functional-movement window FROM:TO, seconds (hip swings, squats)");
  cal->add_flag("--store", ca->store,
                "Also store the calibration in every node file (attribute body_calibration_json)");
  cal->callback([ca] { run_calibrate(*ca); });

  auto aa = std::make_shared<SessionArgs>();
  CLI::App* ang = body->add_subcommand("angles", "Joint angles (ISB) of every sample, as CSV");
  add_session_options(ang, *aa);
  ang->add_option("--calibration", aa->calibration,
                  "Body calibration JSON (default: the one stored in the recording)");
  ang->add_option("-o,--output", aa->output, "CSV to write")->required();
  ang->callback([aa] { run_angles(*aa); });

  auto ba = std::make_shared<SessionArgs>();
  CLI::App* bvh = body->add_subcommand("bvh", "BVH animation (Blender opens it)");
  add_session_options(bvh, *ba);
  bvh->add_option("--calibration", ba->calibration,
                  "Body calibration JSON (default: the one stored in the recording)");
  bvh->add_option("-o,--output", ba->output, "BVH file to write")->required();
  bvh->add_option("--decimate", ba->decimate, "Write every N-th sample")
      ->check(CLI::PositiveNumber);
  bvh->callback([ba] { run_bvh(*ba); });

  auto sa = std::make_shared<SessionArgs>();
  CLI::App* sto = body->add_subcommand(
      "sto", "OpenSim OpenSense orientations (.sto), one <segment>_imu column per segment");
  add_session_options(sto, *sa);
  sto->add_option("--calibration", sa->calibration,
                  "Body calibration JSON (default: the one stored in the recording)");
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
  ev->add_flag("--functional", ea->functional_only,
               "Only the static + functional calibration (default: both)");
  ev->add_flag("--no-functional-phase", ea->no_functional_phase,
               "No hip swings and squats before the gait: the functional calibration uses the "
               "first 10 s of gait");
  ev->add_option("--plot", ea->plot, "Hip and knee flexion vs truth figure (.png or .svg)");
  ev->callback([ea] { run_eval(*ea); });
}

}  // namespace mimu::cli
