// The hub's acquisition pipeline: one thread, paced by a sync tick
// (steady_clock, sleep_until plus a short spin), reads one tick from the
// node source, applies each node's calibration (Eq. 4-6), runs one filter per
// node, lets the stage (plugins) derive values, and offers the frame to every
// consumer without waiting on any. A missing, late or corrupt node sample is
// flagged and counted and the node's last values are held; when the node
// returns it goes through the filter again. Rate, filter and calibration
// changes are requested from any thread and take effect at the next tick.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "mimu/eval/node_front_end.hpp"
#include "mimu/hub/acquisition/clock_model.hpp"
#include "mimu/hub/acquisition/frame_sink.hpp"
#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/sensor/calibration.hpp"

namespace mimu::hub {

/// The hub's rate presets (Hz).
const std::vector<double>& rate_presets();
bool is_rate_preset(double hz);

/// Monotonic time in ns, the clock of every hub timestamp (CLOCK_MONOTONIC,
/// the same in every process of the machine, so a local client can measure
/// latency against it).
std::int64_t hub_now_ns();

/// Puts the calling thread under SCHED_FIFO at `priority` (1-99); false when
/// the system refuses (no CAP_SYS_NICE / rtprio limit). 0 does nothing.
bool make_thread_realtime(int priority);

struct PipelineOptions {
  std::string filter = "robust";
  nlohmann::json filter_params = nlohmann::json::object();
  double speed = 1.0;  // tick pacing: 1 real time, 2 twice as fast, 0 as fast as possible
  bool start_running = true;
  int realtime_priority = 0;  // SCHED_FIFO priority of the acquisition thread (0: normal)
};

struct NodeCounters {
  std::uint64_t ok = 0, missing = 0, late = 0, corrupt = 0;
  std::uint64_t dropouts = 0;  // times the node went from delivering to silent
  std::uint64_t returns = 0;   // times it came back after a drop-out
  bool present = false;        // its last tick delivered a sample
  // The node clock against the hub's (clock_model.hpp): hub receive time =
  // device time + offset, drifting by drift_ppm; residual of the fit.
  double clock_offset_ns = 0, clock_drift_ppm = 0, clock_residual_ns = 0;
};

struct PipelineStatus {
  bool running = false;
  bool ended = false;  // the source has ended (a replay at its end)
  std::uint64_t ticks = 0;
  double rate_hz = 0;
  std::string filter;
  std::uint64_t late_ticks = 0;  // ticks that started more than one period after their deadline
  double max_lag_ms = 0;         // largest start delay of a tick against its deadline
  double mean_tick_work_us = 0;  // mean time to process one tick
  std::vector<NodeCounters> nodes;
  std::vector<std::string> stage_failures;  // messages of failed plugins, oldest first
};

class Pipeline {
 public:
  /// `calibrations` per node (missing entries: identity). Throws
  /// fusion::ParamError for a bad filter or parameters.
  Pipeline(std::unique_ptr<NodeSource> source, std::vector<sensor::NodeCalibration> calibrations,
           PipelineOptions opt);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  /// Starts the acquisition thread.
  void launch();
  /// Stops the thread (the pipeline cannot be launched again).
  void shutdown();

  /// Pause and resume acquisition; the tick count goes on where it stopped.
  void set_running(bool run);
  /// Throws std::invalid_argument for a rate that is not a preset the source supports.
  void set_rate(double hz);
  /// Validates (throws fusion::ParamError) and switches every node's filter at the next tick.
  void set_filter(const std::string& name, const nlohmann::json& params = nlohmann::json::object());
  /// Throws std::out_of_range for a bad node index.
  void set_calibration(std::size_t node, const sensor::NodeCalibration& cal);
  sensor::NodeCalibration calibration(std::size_t node) const;

  void add_consumer(std::shared_ptr<FrameConsumer> c);
  void remove_consumer(const FrameConsumer* c);
  /// The stage between fusion and consumers (null: none).
  void set_stage(std::shared_ptr<FrameStage> stage);

  std::vector<NodeInfo> nodes() const { return nodes_; }
  PipelineStatus status() const;
  /// Waits until `ticks` ticks have been produced, the source ended or `timeout` passed.
  bool wait_for_ticks(std::uint64_t ticks, std::chrono::milliseconds timeout) const;

 private:
  void run();
  void apply_pending();
  void process_tick(Frame& frame, const std::vector<RawNodeSample>& raw);
  void make_filters(const std::string& name, const nlohmann::json& params);

  std::unique_ptr<NodeSource> source_;
  std::vector<NodeInfo> nodes_;
  PipelineOptions opt_;

  // Pipeline-thread state.
  std::vector<eval::NodeFrontEnd<double>> fusion_;  // per node: calibrate, bias, filter
  std::vector<ClockModel> clocks_;                  // per node: device clock -> hub clock
  std::vector<sensor::NodeCalibration> calibrations_;
  std::vector<NodeCounters> counters_;  // copied into status_ once per tick
  std::shared_ptr<const Frame> last_frame_;

  // Requests from other threads, applied at the next tick.
  mutable std::mutex pending_mutex_;
  std::optional<double> pending_rate_;
  std::optional<std::pair<std::string, nlohmann::json>> pending_filter_;
  std::vector<std::optional<sensor::NodeCalibration>> pending_cal_;
  std::atomic<bool> has_pending_{false};

  mutable std::mutex consumers_mutex_;
  std::vector<std::shared_ptr<FrameConsumer>> consumers_;
  std::shared_ptr<FrameStage> stage_;

  mutable std::mutex status_mutex_;
  mutable std::condition_variable status_cv_;
  PipelineStatus status_;
  double work_ns_sum_ = 0;

  std::atomic<bool> running_{true};
  std::atomic<bool> stop_{false};
  std::mutex run_mutex_;
  std::condition_variable run_cv_;
  std::thread thread_;
};

}  // namespace mimu::hub
