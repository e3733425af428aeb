#include "mimu/hub/server/live_mag_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "mimu/calib/magnetometer_calibration.hpp"
#include "mimu/calib/quality_gate.hpp"
#include "mimu/sensor/calibration_image.hpp"

namespace mimu::hub {

using nlohmann::json;

namespace {
// The coverage is recomputed after this many new magnetometer samples: the
// 200-cell count runs over at most kCoverageSamples readings.
constexpr std::size_t kCoverageEvery = 100;
constexpr std::size_t kCoverageSamples = 4000;  // bounds the work on the acquisition thread
}  // namespace

LiveMagCalibration::LiveMagCalibration(Pipeline& pipeline, std::filesystem::path out_dir,
                                       double max_sweep_s)
    : pipeline_(pipeline), out_dir_(std::move(out_dir)), max_sweep_s_(max_sweep_s) {}

LiveMagCalibration::~LiveMagCalibration() {
  if (worker_.joinable()) worker_.join();
}

void LiveMagCalibration::offer(const FrameEvent& ev) {
  std::lock_guard lock(mu_);
  if (phase_ != Phase::kSweeping) return;
  const Frame& f = *ev.frame;
  if (node_ >= f.nodes.size()) return;
  const NodeFrame& n = f.nodes[node_];
  if (n.raw.status != NodeStatus::kOk) return;  // held values are not readings
  if (rate_hz_ == 0) rate_hz_ = f.rate_hz;
  if (f.rate_hz != rate_hz_ ||
      static_cast<double>(gyr_.size()) >= max_sweep_s_ * std::max(rate_hz_, 1.0))
    return;  // one rate per fit; the capture is bounded
  const double nan = std::numeric_limits<double>::quiet_NaN();
  gyr_.push_back(n.raw.gyr);
  acc_.push_back(n.raw.acc);
  mag_.push_back(n.raw.has_mag ? n.raw.mag : Eigen::Vector3d::Constant(nan));
  if (n.raw.has_mag) {
    lo_ = mag_samples_ == 0 ? n.raw.mag : Eigen::Vector3d(lo_.cwiseMin(n.raw.mag));
    hi_ = mag_samples_ == 0 ? n.raw.mag : Eigen::Vector3d(hi_.cwiseMax(n.raw.mag));
    raw_.push_back(n.raw.mag);
    if (++mag_samples_ % kCoverageEvery == 0) {
      // Directions about the middle of the readings' box, a first estimate
      // of the hard iron that needs no calibration: the sweep's coverage as
      // the fit will count it, whatever the node's calibration is now.
      const Eigen::Vector3d centre = 0.5 * (lo_ + hi_);
      directions_.clear();
      const std::size_t stride = std::max<std::size_t>(1, raw_.size() / kCoverageSamples);
      for (std::size_t i = 0; i < raw_.size(); i += stride)
        if ((raw_[i] - centre).norm() > 0) directions_.push_back((raw_[i] - centre).normalized());
      coverage_ = calib::sphere_coverage(directions_);
    }
  }
}

json LiveMagCalibration::start(std::size_t node) {
  if (node >= pipeline_.nodes().size())
    throw std::invalid_argument("field 'node' must be a node index below " +
                                std::to_string(pipeline_.nodes().size()));
  {
    std::lock_guard lock(mu_);
    if (phase_ != Phase::kIdle)
      throw std::runtime_error("a magnetometer calibration of node " + std::to_string(node_) +
                               " is running already");
    phase_ = Phase::kSweeping;
    node_ = node;
    rate_hz_ = 0;
    mag_.clear();
    acc_.clear();
    gyr_.clear();
    directions_.clear();
    raw_.clear();
    coverage_ = 0;
    mag_samples_ = 0;
  }
  if (cue_) cue_(node, "sweep");
  return {{"node", node}, {"phase", "sweeping"}};
}

json LiveMagCalibration::cancel() {
  std::size_t node = 0;
  {
    std::lock_guard lock(mu_);
    if (phase_ != Phase::kSweeping) throw std::runtime_error("no magnetometer sweep is running");
    phase_ = Phase::kIdle;
    node = node_;
    mag_.clear();
    acc_.clear();
    gyr_.clear();
    directions_.clear();
    raw_.clear();
  }
  if (cue_) cue_(node, "stop");
  return {{"node", node}, {"phase", "idle"}};
}

json LiveMagCalibration::stop() {
  std::size_t node = 0;
  {
    std::lock_guard lock(mu_);
    if (phase_ != Phase::kSweeping) throw std::runtime_error("no magnetometer sweep is running");
    phase_ = Phase::kFitting;
    node = node_;
    if (worker_.joinable()) worker_.join();  // the previous fit has finished: the phase was idle
    worker_ = std::thread([this, node, rate = rate_hz_, m = std::move(mag_), a = std::move(acc_),
                           g = std::move(gyr_)]() mutable {
      fit(node, rate, std::move(m), std::move(a), std::move(g));
    });
    mag_.clear();
    acc_.clear();
    gyr_.clear();
    raw_.clear();
    directions_.clear();
  }
  if (cue_) cue_(node, "stop");
  return {{"node", node}, {"phase", "fitting"}};
}

void LiveMagCalibration::fit(std::size_t node, double rate_hz, std::vector<Eigen::Vector3d> mag,
                             std::vector<Eigen::Vector3d> acc, std::vector<Eigen::Vector3d> gyr) {
  json out = {{"node", node}, {"passed", false}, {"applied", false}};
  try {
    const sensor::NodeCalibration old = pipeline_.calibration(node);
    calib::MagCalOptions opt;
    opt.gyr_cal = old.gyr;
    const calib::MagCalResult r =
        calib::calibrate_magnetometer(mag, acc, gyr, rate_hz, old.acc, opt);
    const calib::GateResult gate = calib::gate_magnetometer(r);
    out["coverage"] = r.coverage;
    out["field_ut"] = r.field_ut;
    out["dip_deg"] = r.dip_deg;
    out["heldout_norm_std_ut"] = r.heldout_norm_std_ut;
    out["alignment_deg"] = r.alignment_angle_deg;
    out["checks_passed"] = gate.passed;
    out["checks_failed"] = gate.failed;
    out["advice"] = gate.advice;
    out["warnings"] = r.warnings;
    if (gate.ok()) {
      sensor::NodeCalibration cal = old;
      cal.mag = r.calibration;
      const std::string stem = "node" + std::to_string(node) + "_magcal";
      const std::filesystem::path js = out_dir_ / (stem + ".json"),
                                  img = out_dir_ / (stem + ".bin");
      sensor::write_calibration_json(js.string(), cal);
      sensor::write_calibration_image(img.string(), cal);
      pipeline_.set_calibration(node, cal);
      out["passed"] = true;
      out["applied"] = true;
      out["files"] = {js.string(), img.string()};
      const auto& s = cal.mag.scale_misalignment();
      const auto& b = cal.mag.bias();
      out["mag"] = {
          {"scale_misalignment",
           {{s(0, 0), s(0, 1), s(0, 2)}, {s(1, 0), s(1, 1), s(1, 2)}, {s(2, 0), s(2, 1), s(2, 2)}}},
          {"bias", {b.x(), b.y(), b.z()}}};
    }
  } catch (const std::exception& e) {
    out["error"] = e.what();
  }
  std::lock_guard lock(mu_);
  last_ = std::move(out);
  phase_ = Phase::kIdle;
}

json LiveMagCalibration::status() const {
  std::lock_guard lock(mu_);
  static const char* const names[] = {"idle", "sweeping", "fitting"};
  json j = {{"phase", names[static_cast<int>(phase_)]}, {"last", last_}};
  if (phase_ != Phase::kIdle) {
    j["node"] = node_;
    j["samples"] = mag_samples_;
    j["seconds"] = rate_hz_ > 0 ? static_cast<double>(gyr_.size()) / rate_hz_ : 0.0;
    j["coverage"] = coverage_;
  }
  return j;
}

}  // namespace mimu::hub
