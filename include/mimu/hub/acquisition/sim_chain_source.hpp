// The simulated daisy chain (the hub's default source, so that
// `mimu hub` runs anywhere): N nodes driven by the simulator's lower-body
// walking scenario. The 7 segments (pelvis, thighs, shanks, feet) are
// simulated once at 1 kHz for `loop_s` seconds and played in a loop; node i
// plays segment i % 7, chains beyond the first start later in the loop, so
// that any node count runs. Each node has its own clock (offset and drift),
// sample counter and magnetometer rate, as a real node would. Faults can be
// injected per node (drop-out, late, corrupt) to test the pipeline. Told to
// stand (cue_subject), the simulated subject slows into its rest pose and
// later walks on, simulated sample by sample as it plays (sim::NodeStream),
// so that the readings follow the motion the truth describes.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/sensor/calibration.hpp"
#include "mimu/sim/scenario.hpp"
#include "mimu/sim/simulator.hpp"

namespace mimu::hub {

struct SimChainOptions {
  int nodes = 7;
  double rate_hz = 1000.0;
  double loop_s = 20.0;  // length of the simulated walk that is played in a loop
  std::uint64_t seed = 1;
  std::string scenario = "walking";  // any lower-body gait scenario: walking | running
};

class SimChainSource : public NodeSource {
 public:
  /// Simulates the segments (about 0.004 s of CPU per simulated second per segment).
  /// Throws std::invalid_argument for a bad option.
  explicit SimChainSource(const SimChainOptions& opt);

  ~SimChainSource() override;
  std::vector<NodeInfo> nodes() const override { return info_; }
  bool supports_rate(double hz) const override;
  void set_rate(double hz) override;
  double rate() const override { return rate_.load(); }
  bool read_tick(std::uint64_t tick, std::vector<RawNodeSample>& out) override;

  /// Each node's calibration record as the node would store it (Eq. 1-3's S, b).
  std::vector<sensor::NodeCalibration> calibrations() const;
  /// Each node's true orientation at its last sample (for tests).
  math::Quat<double> truth(std::size_t node) const;
  /// The true orientation of the segment node `node` is strapped to, at its
  /// last sample (the simulator's segment frame: x forward, y left, z up in
  /// the N-pose; for tests, read on the acquisition thread or after it).
  math::Quat<double> truth_segment(std::size_t node) const;

  /// Fault injection: from now on node `node` reports `status` for `ticks`
  /// ticks (kMissing: silent; kLate: delivered late; kCorrupt: CRC failure).
  void inject_fault(std::size_t node, NodeStatus status, std::uint64_t ticks);

  /// The simulated subject follows the page's instructions. "stand": still
  /// in the opening rest, it stays there; walking, it slows into the N-pose
  /// where it is over sim::GaitParams::stop_ramp_s (minimum jerk; once at
  /// full pace if it is still speeding up) and stands. "move": it walks on,
  /// ramping up over the gait's ramp_s, and once at full pace plays the
  /// loop again where the uninterrupted walk is at the same stride phase and
  /// place (told to stand meanwhile, it stops again from there). Every node
  /// of a chain stops and walks on together. Anything else is ignored.
  void cue_subject(const std::string& cue);
  /// The node's owner picks it up for a hand-held magnetometer sweep
  /// (sim/mag_sweep.hpp, "sweep") or straps it back on ("stop"): while
  /// sweeping the node plays the simulator's magsweep motion read through
  /// the node's own sensor errors (raw = S true + b, Eq. 1-3). The sweep is
  /// simulated on a thread at the first "sweep" cue; until it is ready the
  /// node reports no sample.
  /// Throws std::out_of_range for a bad node.
  void cue_node(std::size_t node, const std::string& cue);

  static constexpr double kBaseRateHz = 1000.0;

 private:
  struct Segment {
    std::vector<Eigen::Vector3d> gyr, acc, mag;  // raw, mag NaN between its samples
    std::vector<Eigen::Vector4d> quat;
    sensor::NodeCalibration calibration;
  };
  struct NodeState {
    std::size_t segment = 0;
    double position = 0;  // in base samples, into the segment's loop
    std::uint16_t counter = 0;
    std::int64_t clock_offset_ns = 0;
    double clock_drift = 0;  // fractional (ppm * 1e-6)
    std::int64_t device_time_ns = 0;
    NodeStatus fault = NodeStatus::kOk;
    std::uint64_t fault_ticks = 0;
    Eigen::Vector4d last_quat = Eigen::Vector4d(1, 0, 0, 0);
    bool sweeping = false;
    // A stop (and a walk on): the motion sample by sample from the stop's
    // scenario, from loop position stream_from on; back to the loop once
    // the stream's time reaches back_at_s, at the time shifted by shift_s.
    std::shared_ptr<const sim::Scenario> transition;
    std::unique_ptr<sim::NodeStream> stream;
    double stream_from = 0, next_t = 0;
    bool restarting = false;
    bool stand_pending = false;  // told to stand while walking on
    double back_at_s = 0, shift_s = 0;
    std::size_t sweep_index = 0;
  };

  std::vector<Segment> segments_;
  static Segment simulate_sweep(std::uint64_t seed);
  Segment sweep_;  // error-free sweep readings; read only once sweep_ready_
  std::atomic<bool> sweep_ready_{false};
  std::thread sweep_thread_;  // started by the first "sweep" cue
  std::mutex sweep_start_mutex_;
  std::uint64_t seed_ = 1;
  std::vector<NodeInfo> info_;
  std::vector<NodeState> state_;
  std::atomic<double> rate_;
  std::mutex fault_mutex_;
  std::size_t loop_samples_ = 0;
  std::size_t loop_from_ = 0;   // where the loop starts again (after the standing rest)
  std::size_t rest_to_ = 0;     // end of the standing rest, in base samples
  bool standing_ = false;       // cue_subject("stand") in the opening rest; guarded by fault_mutex_
  sim::ScenarioConfig config_;  // the loop's session
  sim::Scenario scenario_;
  sim::SimOptions sim_options_;
  // The loop's scenario with a stop at stop_s (and a walk on at restart_s).
  std::shared_ptr<const sim::Scenario> transition_scenario(double stop_s, double restart_s) const;
  struct Made {
    double stop_s, restart_s;
    std::shared_ptr<const sim::Scenario> scenario;
  };
  std::vector<Made> made_;  // the latest transition scenarios; guarded by fault_mutex_
  std::shared_ptr<const sim::Scenario> scenario_for(double stop_s, double restart_s);
  void begin_stop(NodeState& st);
  void play_stream(NodeState& st, std::size_t steps, RawNodeSample& r);
};

}  // namespace mimu::hub
