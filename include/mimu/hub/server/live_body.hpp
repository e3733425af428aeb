// The body model run live in the hub: every tick's node orientations become
// segment orientations (sensor-to-segment calibration, body/calibration.hpp),
// joint angles (ISB, body/joint_angles.hpp) and joint positions of a stick
// figure, for the protocol, the event stream and the web page.
//
// Calibration runs against the running suit as `mimu body calibrate` does
// offline: the subject stands still in the N-pose for `static_s`, then makes
// the functional movements (walking, knee and ankle flexion) for
// `functional_s`; the frames of both phases are captured here and the
// calibration is solved on a worker thread, never on the acquisition
// thread. Until then the model's nominal strapping (node_axes) stands in,
// when every segment has one. A heading reset (body/reset.hpp) turns every
// segment onto the root segment's heading at the latest frame.
//
// With the robust filter a solved calibration also runs the chain-wide
// stance tilt correction (body/stance_tilt.hpp) as the offline body commands
// do: one body::StanceTilt per calibration, fed every frame on the
// acquisition thread, its last turn applied to the segments served between
// frames. It turns every segment of a foot's chain together, so the joint
// angles are those without it. The correction is measured and applied in
// one heading frame: the magnetometer's (9D, the hub's filters unless their
// parameters turn it off). In 6D the live segments' headings are tied by the
// static calibration's heading offsets alone; the offline joint-heading
// correction, which runs before this one there, has no live counterpart.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "mimu/body/calibration.hpp"
#include "mimu/body/skeleton.hpp"
#include "mimu/body/stance_tilt.hpp"
#include "mimu/hub/acquisition/frame_sink.hpp"
#include "mimu/hub/acquisition/node_source.hpp"
#include "mimu/hub/acquisition/pipeline.hpp"

namespace mimu::hub {

struct LiveBodyOptions {
  /// Longest capture accepted for one phase, s (bounds the memory a request can ask for).
  double max_phase_s = 30.0;
  /// Filter settling at the start of the still phase, s: the N-pose window
  /// starts this late (the orientation may have moved just before).
  double settle_s = 1.0;
  body::CalibrationOptions calibration;
  /// The stance tilt correction: kAuto runs it while the filter is the
  /// robust one (body::stance_tilt_applies), as offline.
  body::StanceTiltMode stance_tilt = body::StanceTiltMode::kAuto;
  body::StanceTiltOptions stance_tilt_options;
  /// The filter the pipeline runs its nodes with (PipelineOptions::filter);
  /// LiveBody::set_filter follows a change.
  std::string filter = PipelineOptions{}.filter;
};

class LiveBody : public FrameConsumer {
 public:
  /// Finds each segment's node among `nodes` by name; body::BodyError naming
  /// the segment and its missing node.
  LiveBody(body::BodyModel model, const std::vector<NodeInfo>& nodes, LiveBodyOptions opt = {});
  ~LiveBody() override;
  LiveBody(const LiveBody&) = delete;
  LiveBody& operator=(const LiveBody&) = delete;

  void offer(const FrameEvent& event) override;

  /// Starts a calibration: still for static_s, then functional movements for
  /// functional_s (each 1 s to max_phase_s). Throws std::invalid_argument
  /// for a bad duration, std::runtime_error while one is running.
  nlohmann::json start_calibration(double static_s, double functional_s);
  /// Heading reset at the latest frame (target: the root segment's heading,
  /// or target_rad). Throws std::runtime_error before the first frame or
  /// without a calibration.
  nlohmann::json reset_heading(std::optional<double> target_rad);

  /// {"model", "segments", "joints" [{name, type, side, channels}],
  /// "calibration": {state, phase, progress, method, error, warnings, ...}}.
  nlohmann::json status() const;
  /// Angles, segment orientations and joint positions of one frame:
  /// {"tick", "angles": [[3 deg] per joint], "segments": [{"q", "p", "ends"}]}
  /// or null without a calibration.
  nlohmann::json pose(const Frame& frame) const;
  /// pose() of the latest frame (null before the first one).
  nlohmann::json latest() const;
  /// The active calibration as the body layer writes it (null: none).
  nlohmann::json calibration_json() const;

  /// The pipeline now runs `filter` (Pipeline::set_filter): the stance tilt
  /// correction starts again from zero, or stops for a filter it does not
  /// apply to.
  void set_filter(const std::string& filter);

  /// Called with "stand" when the still phase starts and "move" when the
  /// functional one does (the simulated subject follows it; a real one
  /// follows the page).
  void set_cue(std::function<void(const std::string&)> cue) { cue_ = std::move(cue); }

 private:
  enum class Phase { kIdle, kStill, kMoving, kSolving };
  void solve(std::vector<body::NodeSeries> series, double static_s, double functional_s);

  body::BodyModel model_;
  LiveBodyOptions opt_;
  std::vector<std::size_t> node_of_segment_;  // model order -> node index
  std::vector<int> joints_;                   // segments with a parent, model order
  std::function<void(const std::string&)> cue_;

  mutable std::mutex mu_;
  std::shared_ptr<const body::BodyCalibration> cal_;  // null: none
  std::string cal_source_;                            // "nominal", "calibrated", "none"
  std::shared_ptr<const Frame> last_;
  Phase phase_ = Phase::kIdle;
  double static_s_ = 0, functional_s_ = 0;
  // Sample time since the still phase began (one 1 / rate per frame), not
  // the frames' arrival times: a session played slower than real time (a
  // loaded machine, a replay) keeps its phases on the motion's own clock.
  // Negative until the first frame.
  double phase_t_s_ = -1.0;
  // Set from the start until the "stand" cue has been given: the still
  // phase counts from the first frame after the cue, not after the request
  // (a control thread preempted between the two would otherwise leave the
  // subject's stop inside the static window).
  bool awaiting_cue_ = false;
  std::vector<body::NodeSeries> series_;  // the capture, model order
  // The stance tilt correction of the solved calibration (empty: none, or
  // the nominal strapping), updated by offer() while tilt_on_; tilt_new_ is
  // it as built, to start again from after a filter change. A heading reset
  // keeps it: it reads only the segments' frames in their sensors.
  std::optional<body::StanceTilt> tilt_, tilt_new_;
  bool tilt_on_ = false;             // the filter is one it applies to
  bool tilt_started_ = false;        // tilt_ has had its first frame
  std::vector<body::Quatd> tilt_q_;  // offer()'s scratch, model order
  std::vector<Eigen::Vector3d> tilt_gyr_, tilt_acc_;
  std::string error_;
  std::vector<std::string> warnings_;
  std::uint64_t calibrations_ = 0;
  std::thread worker_;
  std::atomic<bool> stopping_{false};
};

}  // namespace mimu::hub
