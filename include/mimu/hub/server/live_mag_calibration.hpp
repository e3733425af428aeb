// In-field magnetometer calibration of one node of the running chain: the
// node is taken off and swept by hand through every orientation (start),
// its raw readings are captured while the coverage of the sphere is reported
// as it fills, and at stop the sweep is fitted (calib/magnetometer_calibration.hpp:
// ellipsoid, coverage, alignment to the accelerometer) on a worker thread.
// Only when the quality gate (calib/quality_gate.hpp) passes is the new
// magnetometer S and b written, as the calibration JSON and the node's
// EEPROM image, and applied to the node in the pipeline; otherwise the node
// keeps its calibration and the status names the failed checks.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "mimu/hub/acquisition/frame_sink.hpp"
#include "mimu/hub/acquisition/pipeline.hpp"

namespace mimu::hub {

class LiveMagCalibration : public FrameConsumer {
 public:
  /// Files go to `out_dir` as node<i>_magcal.json and node<i>_magcal.bin.
  LiveMagCalibration(Pipeline& pipeline, std::filesystem::path out_dir, double max_sweep_s = 120.0);
  ~LiveMagCalibration() override;
  LiveMagCalibration(const LiveMagCalibration&) = delete;
  LiveMagCalibration& operator=(const LiveMagCalibration&) = delete;

  void offer(const FrameEvent& event) override;

  /// Starts capturing node `node`. Throws std::runtime_error while a sweep
  /// or a fit runs, std::invalid_argument for a bad node.
  nlohmann::json start(std::size_t node);
  /// Ends the capture and fits it (the reply comes at once; the outcome is in status()).
  nlohmann::json stop();
  /// Drops the capture without fitting.
  nlohmann::json cancel();
  /// {"phase": idle|sweeping|fitting, "node", "seconds", "samples",
  /// "coverage", "last": {node, passed, applied, checks_passed,
  /// checks_failed, advice, files, error}}.
  nlohmann::json status() const;

  /// Called with (node, "sweep") at start and (node, "stop") at stop/cancel
  /// (the simulated node follows it).
  void set_cue(std::function<void(std::size_t, const std::string&)> cue) { cue_ = std::move(cue); }

 private:
  enum class Phase { kIdle, kSweeping, kFitting };
  void fit(std::size_t node, double rate_hz, std::vector<Eigen::Vector3d> mag,
           std::vector<Eigen::Vector3d> acc, std::vector<Eigen::Vector3d> gyr);

  Pipeline& pipeline_;
  std::filesystem::path out_dir_;
  double max_sweep_s_;
  std::function<void(std::size_t, const std::string&)> cue_;

  mutable std::mutex mu_;
  Phase phase_ = Phase::kIdle;
  std::size_t node_ = 0;
  double rate_hz_ = 0;
  std::vector<Eigen::Vector3d> mag_, acc_, gyr_;  // raw, per tick; mag NaN between its samples
  std::vector<Eigen::Vector3d> raw_;              // the magnetometer readings alone
  std::vector<Eigen::Vector3d> directions_;       // about the readings' centre, for coverage
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero(), hi_ = Eigen::Vector3d::Zero();
  double coverage_ = 0;
  std::size_t mag_samples_ = 0;
  nlohmann::json last_;
  std::thread worker_;
};

}  // namespace mimu::hub
