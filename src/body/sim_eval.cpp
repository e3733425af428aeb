#include "mimu/body/sim_eval.hpp"

#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <exception>
#include <numbers>
#include <thread>

#include "mimu/body/joint_heading.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/math/units.hpp"
#include "mimu/sim/node_recording.hpp"
#include "mimu/sim/scenario.hpp"
#include "mimu/sim/soft_tissue.hpp"

namespace mimu::body {
namespace {

// Runs fn(i) for every i < n on this thread and one helper (the node
// simulations and fusions are independent; the machine has 2 cores). The
// first error of any node is rethrown here, after both threads are done.
template <class Fn>
void for_each_node_on_two_threads(std::size_t n, Fn fn) {
  std::vector<std::exception_ptr> errors(n);
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < n; i = next++) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::thread helper(worker);
  worker();
  helper.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

Quatd sim_to_isb() {
  // ISB axes in the sim's segment frame: x = x, y = z (up), z = -y (right):
  // a +90 degree turn about x.
  const double h = std::sqrt(0.5);
  return Quatd(h, h, 0, 0);
}

SimSession simulate_session(const BodyModel& model, const SimSessionOptions& opt) {
  if (opt.scenario != "walking" && opt.scenario != "running")
    throw BodyError(fmt::format("simulate_session: '{}' is not walking or running", opt.scenario));
  sim::ScenarioConfig c = sim::default_config(opt.scenario);
  c.seed = opt.seed;
  c.rate_hz = opt.rate_hz;
  c.internal_rate_hz = opt.internal_rate_hz;
  c.gait.mount_offset_deg = opt.mount_offset_deg;
  if (opt.path_radius_m > 0) c.gait.path_radius_m = opt.path_radius_m;
  c.gait.mount_random = opt.mount_random;
  c.gait.functional_calibration = opt.functional_phase;
  const sim::GaitModel gait(c.gait, c.seed);
  SimSession s;
  s.model = model;
  if (opt.mount_random)  // nothing is known of the strapping
    for (Segment& seg : s.model.segments) seg.has_node_axes = false;
  s.gait = gait.params();
  s.gait_start_s = gait.gait_start_s();
  s.full_gait_s = s.gait_start_s + gait.params().ramp_s;
  s.duration_s = s.full_gait_s + opt.walk_s;
  c.duration_s = s.duration_s;
  s.static_window = {0.5, gait.params().initial_rest_s - 0.2};
  // The functional movements and then 10 s of walking: the feet stay flat
  // in the squats and the pelvis sways only in gait.
  s.functional_window =
      TimeWindow{opt.functional_phase ? gait.params().initial_rest_s : s.full_gait_s,
                 s.full_gait_s + std::min(10.0, opt.walk_s)};
  sim::Scenario sc = sim::build_scenario(c);
  std::vector<sim::SoftTissueWobble> wobble;
  if (opt.soft_tissue_scale > 0)
    wobble = sim::add_soft_tissue_wobble(sc, opt.soft_tissue_scale, gait.params().initial_rest_s,
                                         c.seed);
  const sim::SimOptions so = sim::sim_options(c);

  // The sim's node for each model segment.
  std::vector<std::size_t> index;
  for (const Segment& seg : model.segments) {
    std::size_t found = sc.nodes.size();
    for (std::size_t i = 0; i < sc.nodes.size(); ++i)
      if (sc.nodes[i].name == seg.node) found = i;
    if (found == sc.nodes.size())
      throw BodyError(fmt::format("{}: node '{}' of segment '{}' is not a simulated segment",
                                  model.source, seg.node, seg.name));
    index.push_back(found);
  }
  const std::size_t n = index.size();
  s.nodes.resize(n);
  s.truth.names.resize(n);
  s.truth.quats.resize(n);
  s.truth_segment_in_sensor.resize(n);
  s.recordings.resize(n);
  s.sensor_calibrations.resize(n);
  for_each_node_on_two_threads(n, [&](std::size_t i) {
    const sim::NodeOutput out = sim::simulate_node(sc, index[i], so);
    s.recordings[i] = sim::to_recording(out);
    s.sensor_calibrations[i] = out.calibration;
    eval::RunOptions ro;
    ro.filter = opt.filter;
    ro.calibration = out.calibration;
    ro.use_magnetometer = opt.use_magnetometer;
    if (opt.foot_stance_update) ro = segment_run_options(model, i, ro);
    s.magnetometer = opt.use_magnetometer;
    s.filter = opt.filter;
    s.nodes[i] = fuse_node(s.recordings[i], model.segments[i].node, ro);
    const sim::NodeMount& node = sc.nodes[index[i]];
    const Quatd q_c =
        math::quat_multiply<double>(math::quat_conjugate<double>(node.mount), sim_to_isb());
    s.truth_segment_in_sensor[i] = q_c;
    s.truth.names[i] = model.segments[i].name;
    auto& q = s.truth.quats[i];
    q.reserve(out.quat.size());
    for (std::size_t k = 0; k < out.quat.size(); ++k) {
      // q_sensor = q_segment_sim (x) q_wobble (x) mount: the bone is the
      // sensor without its mount and without the wobble.
      Quatd qs = out.quat[k];
      if (!wobble.empty()) {
        const double t = static_cast<double>(out.time_ns[k]) * 1e-9;
        qs = math::quat_multiply<double>(
            math::quat_multiply<double>(qs, math::quat_conjugate<double>(node.mount)),
            math::quat_conjugate<double>(wobble[index[i]].at(t).q));
        qs = math::quat_multiply<double>(qs, node.mount);
      }
      q.push_back(math::quat_multiply<double>(qs, q_c));
    }
  });
  s.truth.rate_hz = s.nodes.front().rate_hz;
  s.truth.time_s = s.nodes.front().time_s;
  s.analytic_right.reserve(s.truth.time_s.size());
  for (double t : s.truth.time_s) s.analytic_right.push_back(gait.leg_angles(0, t));
  return s;
}

void refuse_session(SimSession& s, const std::string& filter, bool use_magnetometer,
                    bool foot_stance_update) {
  for_each_node_on_two_threads(s.nodes.size(), [&](std::size_t i) {
    eval::RunOptions ro;
    ro.filter = filter;
    ro.calibration = s.sensor_calibrations[i];
    ro.use_magnetometer = use_magnetometer;
    if (foot_stance_update) ro = segment_run_options(s.model, i, ro);
    s.magnetometer = use_magnetometer;
    s.filter = filter;
    s.nodes[i] = fuse_node(s.recordings[i], s.model.segments[i].node, ro);
  });
}

const ChannelError* SessionEvaluation::find(const std::string& channel) const {
  for (const auto& e : errors)
    if (e.channel == channel) return &e;
  return nullptr;
}

SessionEvaluation evaluate_session(const SimSession& s, bool functional, double axial_lowpass_hz,
                                   StanceTiltMode stance_tilt,
                                   const StanceTiltOptions& stance_tilt_options) {
  const auto nodes = match_nodes(s.model, s.nodes);
  SessionEvaluation ev;
  CalibrationOptions copt;
  copt.common_heading = s.magnetometer;
  ev.calibration = calibrate_static(s.model, nodes, s.static_window, copt);
  if (functional) calibrate_functional(s.model, nodes, s.functional_window, ev.calibration, copt);
  auto est_seg = segment_orientations(s.model, ev.calibration, nodes);
  if (!s.magnetometer) correct_joint_headings(s.model, est_seg);
  if (stance_tilt_applies(stance_tilt, s.filter))
    correct_stance_tilt(s.model, ev.calibration, nodes, est_seg, stance_tilt_options);
  lowpass_axial_segments(s.model, est_seg, axial_lowpass_hz);
  ev.estimate = joint_angle_table(s.model, est_seg);
  ev.truth = joint_angle_table(s.model, s.truth);
  const std::size_t from = sample_at(s.nodes.front(), s.full_gait_s);
  const std::size_t to = std::min(ev.estimate.time_s.size(), ev.truth.time_s.size());
  for (std::size_t c = 0; c < ev.estimate.channels.size(); ++c) {
    ChannelError e;
    e.channel = ev.estimate.channels[c];
    double sum = 0;
    for (std::size_t k = from; k < to; ++k) {
      const double d = std::remainder(ev.estimate.values[c][k] - ev.truth.values[c][k], 360.0);
      sum += d * d;
      e.max_abs_deg = std::max(e.max_abs_deg, std::abs(d));
    }
    e.rmse_deg = to > from ? std::sqrt(sum / static_cast<double>(to - from)) : 0.0;
    ev.errors.push_back(e);
  }
  for (std::size_t i = 0; i < est_seg.quats.size(); ++i) {
    double sum = 0;
    const std::size_t end = std::min(to, s.truth.quats[i].size());
    for (std::size_t k = from; k < end; ++k) {
      const double a = math::quat_angle_between<double>(est_seg.quats[i][k], s.truth.quats[i][k]);
      sum += a * a;
    }
    ev.segment_error_deg.push_back(
        end > from ? std::sqrt(sum / static_cast<double>(end - from)) * math::kDegPerRad : 0.0);
  }
  for (std::size_t i = 0; i < ev.calibration.segments.size(); ++i)
    ev.mount_error_deg.push_back(
        math::quat_angle_between<double>(ev.calibration.segments[i].q_segment_in_sensor,
                                         s.truth_segment_in_sensor[i]) *
        math::kDegPerRad);
  return ev;
}

}  // namespace mimu::body
