#include "mimu/hub/acquisition/sim_chain_source.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::hub {

SimChainSource::SimChainSource(const SimChainOptions& opt) : seed_(opt.seed), rate_(opt.rate_hz) {
  if (opt.nodes < 1) throw std::invalid_argument("sim chain: nodes must be at least 1");
  if (!(opt.loop_s >= 1.0)) throw std::invalid_argument("sim chain: loop_s must be at least 1 s");
  if (!supports_rate(opt.rate_hz))
    throw std::invalid_argument("sim chain: rate " + std::to_string(opt.rate_hz) +
                                " Hz is not 100, 200, 500 or 1000");
  sim::ScenarioConfig c = sim::default_config(opt.scenario);
  if (c.scenario != "walking" && c.scenario != "running")
    throw std::invalid_argument("sim chain: scenario '" + opt.scenario +
                                "' is not a lower-body one (walking, running)");
  c.nodes = std::min(opt.nodes, sim::kSegmentCount);
  c.duration_s = opt.loop_s;
  c.rate_hz = kBaseRateHz;
  c.seed = opt.seed;
  // The motion integrated at the node rate (the simulator's default, 10 kHz,
  // is for its truth-consistency checks; the rate only sets the RK4 step of
  // the orientation, the sensors are sampled at the node rate either way):
  // RK4 at 1 ms keeps the truth orientation within 2.8e-7 rad (walking) and
  // 1.1e-5 rad (running) of the analytic one over 20 s, far below the
  // sensors' noise, at a quarter less start-up time than at 2 kHz.
  c.internal_rate_hz = kBaseRateHz;
  config_ = c;
  scenario_ = sim::build_scenario(c);
  sim_options_ = sim::sim_options(c);
  const sim::Scenario& sc = scenario_;
  const sim::SimOptions& so = sim_options_;
  // The segments simulated in step, sample by sample (the samples
  // sim::simulate_node gives, node by node): they ask the one gait model for
  // the same times, whose phase (each standing leg's inverse kinematics,
  // most of the work) it then computes once for all of them.
  const std::size_t n = sim::sample_count(sc, so);
  if (n == 0) throw std::invalid_argument("sim chain: the loop gives no sample");
  std::vector<std::unique_ptr<sim::NodeStream>> streams;
  for (std::size_t i = 0; i < sc.nodes.size(); ++i) {
    streams.push_back(std::make_unique<sim::NodeStream>(sc, i, so));
    Segment s;
    s.gyr.reserve(n);
    s.acc.reserve(n);
    s.mag.reserve(n);
    s.quat.reserve(n);
    s.calibration = streams.back()->calibration();
    segments_.push_back(std::move(s));
  }
  for (std::size_t k = 0; k < n; ++k) {
    for (std::size_t i = 0; i < streams.size(); ++i) {
      const sim::NodeStream::Sample& smp = streams[i]->next();
      Segment& s = segments_[i];
      s.gyr.push_back(smp.gyr);
      s.acc.push_back(smp.acc);
      s.mag.push_back(smp.mag);
      s.quat.push_back(smp.quat);
    }
  }
  loop_samples_ = segments_.front().gyr.size();
  // The loop restarts after the standing rest and the ramp, so that the
  // gyro bias rest is seen once, at the start, as on a real session.
  const double loop_from_s = std::min(c.gait.initial_rest_s + c.gait.ramp_s, 0.5 * opt.loop_s);

  for (int i = 0; i < opt.nodes; ++i) {
    const std::size_t seg = static_cast<std::size_t>(i) % segments_.size();
    const int chain = i / static_cast<int>(segments_.size());
    NodeInfo ni;
    ni.name = chain > 0 ? fmt::format("{}.{}", sc.nodes[seg].name, chain) : sc.nodes[seg].name;
    ni.model = "sim " + c.sensor_preset;
    ni.serial = "sim-" + std::to_string(opt.seed) + "-" + std::to_string(i);
    info_.push_back(ni);
    NodeState st;
    st.segment = seg;
    st.position = chain == 0 ? 0.0
                             : std::fmod(loop_from_s * kBaseRateHz + 137.0 * chain,
                                         static_cast<double>(loop_samples_));
    // Each node's own clock: seconds of offset, tens of ppm of drift.
    st.clock_offset_ns = static_cast<std::int64_t>(1e9 * (1.0 + 0.37 * i));
    st.clock_drift = 1e-6 * (((i * 37) % 101) - 50);
    st.device_time_ns = st.clock_offset_ns;
    state_.push_back(std::move(st));
  }
  loop_from_ = static_cast<std::size_t>(loop_from_s * kBaseRateHz);
  rest_to_ = static_cast<std::size_t>(std::min(c.gait.initial_rest_s, loop_from_s) * kBaseRateHz);
}

void SimChainSource::cue_node(std::size_t node, const std::string& cue) {
  if (node >= state_.size()) throw std::out_of_range("sim chain: no node " + std::to_string(node));
  if (cue != "sweep" && cue != "stop") return;
  // The hand-held sweep is simulated on a thread at the first cue, so that
  // neither the hub's start (nor its CPU while idle) nor the request waits
  // for it; until it is ready the swept node reports no sample (it is in the
  // owner's hand, not yet sweeping), so no gait sample enters the sweep.
  {
    std::lock_guard start(sweep_start_mutex_);
    if (cue == "sweep" && !sweep_thread_.joinable())
      sweep_thread_ = std::thread([this] {
        sweep_ = simulate_sweep(seed_);
        sweep_ready_.store(true, std::memory_order_release);
      });
  }
  std::lock_guard lock(fault_mutex_);
  state_[node].sweeping = cue == "sweep";
  state_[node].sweep_index = 0;
}

SimChainSource::~SimChainSource() {
  if (sweep_thread_.joinable()) sweep_thread_.join();
}

SimChainSource::Segment SimChainSource::simulate_sweep(std::uint64_t seed) {
  Segment sweep;
  try {
    // Error-free readings (only noise): the node's own S and b are put on
    // them as it plays, so the sweep is seen through the node's sensor.
    sim::ScenarioConfig c = sim::default_config("magsweep");
    c.nodes = 1;
    c.duration_s = 60.0;
    c.rate_hz = kBaseRateHz;
    c.seed = seed + 1000;
    // RK4 at the node rate: within 8e-10 rad of the analytic sweep over 60 s.
    c.internal_rate_hz = kBaseRateHz;
    c.calibrated = true;
    // Swept where the sweep is meant to be made: a uniform field, away
    // from the building's steel.
    c.field_variation_ut = 0;
    c.building_sources = 0;
    const sim::Scenario sc = sim::build_scenario(c);
    sim::NodeOutput out = sim::simulate_node(sc, 0, sim::sim_options(c));
    sweep.gyr = std::move(out.gyr);
    sweep.acc = std::move(out.acc);
    sweep.mag = std::move(out.mag);
    sweep.quat = std::move(out.quat);
  } catch (const std::exception&) {
    sweep = Segment{};  // no sweep: the cue is then ignored
  }
  return sweep;
}

std::shared_ptr<const sim::Scenario> SimChainSource::transition_scenario(double stop_s,
                                                                         double restart_s) const {
  sim::GaitParams g = config_.gait;
  g.stop_s = stop_s;
  g.restart_s = restart_s;
  auto model = std::make_shared<const sim::GaitModel>(g, config_.seed);
  auto sc = std::make_shared<sim::Scenario>(scenario_);
  for (std::size_t i = 0; i < sc->nodes.size(); ++i)
    sc->nodes[i].body = std::make_shared<sim::SegmentMotion>(model, static_cast<int>(i));
  return sc;
}

std::shared_ptr<const sim::Scenario> SimChainSource::scenario_for(double stop_s, double restart_s) {
  // One scenario per chain (its nodes share the loop position, so they ask
  // for the same times): one gait model, whose stance cache they share.
  for (const Made& m : made_)
    if (m.stop_s == stop_s && m.restart_s == restart_s) return m.scenario;
  if (made_.size() >= 8) made_.erase(made_.begin());
  made_.push_back({stop_s, restart_s, transition_scenario(stop_s, restart_s)});
  return made_.back().scenario;
}

void SimChainSource::begin_stop(NodeState& st) {
  // The stop starts at the next sample, or at full pace if the subject is
  // still speeding up; until then the loop plays on.
  const double stop_s =
      std::max(st.position / kBaseRateHz, static_cast<double>(loop_from_) / kBaseRateHz);
  st.transition = scenario_for(stop_s, std::numeric_limits<double>::infinity());
  st.stream = std::make_unique<sim::NodeStream>(*st.transition, st.segment, sim_options_, stop_s);
  st.stream_from = stop_s * kBaseRateHz;
  st.next_t = stop_s;
  st.restarting = false;
  st.stand_pending = false;
}

void SimChainSource::cue_subject(const std::string& cue) {
  if (cue != "stand" && cue != "move") return;
  std::lock_guard lock(fault_mutex_);
  if (cue == "stand") {
    for (NodeState& st : state_) {
      if (st.stream && st.restarting) {
        st.stand_pending = true;  // stops again once back at full pace
        continue;
      }
      if (st.stream) continue;  // stopping or standing already
      if (st.position < static_cast<double>(rest_to_)) {
        // Still in the opening rest: it stays there, the rest plays in a loop.
        standing_ = rest_to_ > 1;
        continue;
      }
      begin_stop(st);
    }
    return;
  }
  standing_ = false;
  for (NodeState& st : state_) {
    st.stand_pending = false;
    if (!st.stream) {
      // In the opening rest: walking on starts where the rest ends, so that
      // the motion ramps up from the pose as on a session.
      if (st.position < static_cast<double>(rest_to_)) st.position = static_cast<double>(rest_to_);
      continue;
    }
    if (st.restarting) continue;
    // The walk on's scenario is the stop's until restart_s: a new stream
    // from the next sample carries on the same motion.
    const sim::GaitParams& g = config_.gait;
    const double stop_s = st.stream_from / kBaseRateHz;
    const double restart_s = std::max(st.next_t, stop_s + g.stop_ramp_s);
    st.transition = scenario_for(stop_s, restart_s);
    st.stream = std::make_unique<sim::NodeStream>(*st.transition, st.segment, sim_options_,
                                                  std::max(st.next_t, stop_s));
    st.next_t = std::max(st.next_t, stop_s);
    st.restarting = true;
    sim::GaitParams p = g;
    p.stop_s = stop_s;
    p.restart_s = restart_s;
    const sim::GaitModel timing(p, config_.seed);
    // Back to the loop a stride after full pace: a foot that landed while
    // the subject sped up stands where the ramp put it until its next step
    // (after that the motion is the loop's to rounding, SimTruth.StopAndWalkOn...).
    st.back_at_s =
        timing.restart_s() + timing.params().ramp_s + 1.0 / timing.params().stride_hz + 0.1;
    st.shift_s = timing.time_shift_s();
  }
}

void SimChainSource::play_stream(NodeState& st, std::size_t steps, RawNodeSample& r) {
  const sim::NodeStream::Sample* s = nullptr;
  for (std::size_t j = 0; j < steps; ++j) s = &st.stream->next();
  st.next_t = s->t + static_cast<double>(steps) / kBaseRateHz;
  r.gyr = s->gyr;
  r.acc = s->acc;
  r.has_mag = !std::isnan(s->mag.x());
  r.mag = r.has_mag ? s->mag : Eigen::Vector3d::Zero();
  st.last_quat = s->quat;
  if (st.restarting && st.next_t >= st.back_at_s) {
    // At full pace the walk is the loop's, shifted in time.
    double p = std::round((st.next_t - st.shift_s) * kBaseRateHz);
    const auto lo = static_cast<double>(loop_from_), n = static_cast<double>(loop_samples_);
    if (p >= n) p = lo + std::fmod(p - n, n - lo);
    st.position = p;
    st.stream.reset();
    st.transition.reset();
    st.restarting = false;
    if (st.stand_pending) begin_stop(st);
  }
}

bool SimChainSource::supports_rate(double hz) const {
  return is_rate_preset(hz);
}

void SimChainSource::set_rate(double hz) {
  if (!supports_rate(hz)) throw std::invalid_argument("sim chain: unsupported rate");
  rate_.store(hz);
}

std::vector<sensor::NodeCalibration> SimChainSource::calibrations() const {
  std::vector<sensor::NodeCalibration> out;
  for (std::size_t i = 0; i < state_.size(); ++i) {
    sensor::NodeCalibration c = segments_[state_[i].segment].calibration;
    c.node_id = static_cast<std::uint32_t>(i);
    out.push_back(c);
  }
  return out;
}

math::Quat<double> SimChainSource::truth(std::size_t node) const {
  return state_.at(node).last_quat;
}

math::Quat<double> SimChainSource::truth_segment(std::size_t node) const {
  // q_sensor = q_segment (x) mount (sim/motion.hpp).
  const NodeState& st = state_.at(node);
  return math::quat_multiply<double>(
      st.last_quat, math::quat_conjugate<double>(scenario_.nodes[st.segment].mount));
}

void SimChainSource::inject_fault(std::size_t node, NodeStatus status, std::uint64_t ticks) {
  std::lock_guard lock(fault_mutex_);
  NodeState& st = state_.at(node);
  st.fault = status;
  st.fault_ticks = ticks;
}

bool SimChainSource::read_tick(std::uint64_t, std::vector<RawNodeSample>& out) {
  const double hz = rate_.load();
  const double step = kBaseRateHz / hz;
  const auto period_ns = static_cast<std::int64_t>(std::llround(1e9 / hz));
  out.resize(state_.size());
  const std::int64_t now = hub_now_ns();
  std::lock_guard lock(fault_mutex_);
  for (std::size_t i = 0; i < state_.size(); ++i) {
    NodeState& st = state_[i];
    const Segment& seg = segments_[st.segment];
    RawNodeSample& r = out[i];
    const bool streaming = st.stream && st.position >= st.stream_from;
    if (streaming) {
      play_stream(st, static_cast<std::size_t>(std::llround(step)), r);
    } else {
      const auto k = static_cast<std::size_t>(st.position);
      st.last_quat = seg.quat[k];
      r.gyr = seg.gyr[k];
      r.acc = seg.acc[k];
      r.has_mag = !std::isnan(seg.mag[k].x());
      r.mag = r.has_mag ? seg.mag[k] : Eigen::Vector3d::Zero();
      st.position += step;
      if (standing_ && st.position >= static_cast<double>(rest_to_))
        st.position = std::fmod(st.position, static_cast<double>(rest_to_));
      else if (st.position >= static_cast<double>(loop_samples_))
        st.position = static_cast<double>(loop_from_) +
                      std::fmod(st.position - static_cast<double>(loop_samples_),
                                static_cast<double>(loop_samples_ - loop_from_));
    }
    ++st.counter;  // the node samples whether or not its sample arrives
    st.device_time_ns += static_cast<std::int64_t>(
        std::llround(static_cast<double>(period_ns) * (1.0 + st.clock_drift)));

    r.counter = st.counter;
    r.device_time_ns = st.device_time_ns;
    r.receive_time_ns = now;
    r.status = NodeStatus::kOk;
    if (st.sweeping && !sweep_ready_.load(std::memory_order_acquire)) {
      r.status = NodeStatus::kMissing;
      r.gyr = r.acc = r.mag = Eigen::Vector3d::Zero();
      r.has_mag = false;
    } else if (st.sweeping && !sweep_.gyr.empty()) {
      const std::size_t j = st.sweep_index % sweep_.gyr.size();
      st.sweep_index += static_cast<std::size_t>(std::llround(step));
      const sensor::NodeCalibration& c = seg.calibration;
      r.gyr = c.gyr.scale_misalignment() * sweep_.gyr[j] + c.gyr.bias();
      r.acc = c.acc.scale_misalignment() * sweep_.acc[j] + c.acc.bias();
      r.has_mag = !std::isnan(sweep_.mag[j].x());
      r.mag = r.has_mag ? Eigen::Vector3d(c.mag.scale_misalignment() * sweep_.mag[j] + c.mag.bias())
                        : Eigen::Vector3d::Zero();
    }
    if (st.fault_ticks > 0) {
      --st.fault_ticks;
      r.status = st.fault;
      if (st.fault == NodeStatus::kMissing) {
        r.gyr = r.acc = r.mag = Eigen::Vector3d::Zero();
        r.has_mag = false;
      } else if (st.fault == NodeStatus::kCorrupt) {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        r.gyr = Eigen::Vector3d::Constant(nan);  // what a failed CRC may leave
      }
    }
  }
  return true;
}

}  // namespace mimu::hub
