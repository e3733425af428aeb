// Shared pieces of the experiments (internal to src/exp).
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <string>
#include <vector>

#include "mimu/exp/experiments.hpp"
#include "mimu/io/recording.hpp"
#include "mimu/math/percentile.hpp"
#include "mimu/math/units.hpp"
#include "mimu/plot/plot.hpp"
#include "mimu/sim/scenario.hpp"

namespace mimu::exp::detail {

/// One simulated node with everything the experiments need beside it.
struct SimRun {
  sim::ScenarioConfig config;
  sim::Scenario scenario;
  sim::NodeOutput out;
  io::Recording rec;  // raw readings, ref_quat = truth
};

/// Simulates node 0 of the configured scenario.
SimRun simulate(const sim::ScenarioConfig& c);

/// Runs `filter` over the recording with the node's calibration (Eq. 4-6)
/// and the filter's default in-field gyro bias.
io::Estimates run_filter(const SimRun& s, const std::string& filter);
io::Estimates run_filter(const io::Recording& rec, const sensor::NodeCalibration& cal,
                         const std::string& filter);

std::vector<double> seconds(const std::vector<std::int64_t>& time_ns);
/// ZXY yaw, pitch, roll in degrees (math/euler.hpp).
std::vector<Eigen::Vector3d> euler_deg(const std::vector<Eigen::Vector4d>& q);
using math::wrap_angle_deg;
double rms(const std::vector<double>& v);
using math::percentile;

/// Line colours per filter (and truth), the same in every figure.
std::string filter_color(const std::string& name);
std::string filter_label(const std::string& name);

/// Every `stride`-th sample of a series (figures of long sessions).
plot::Series series(const std::string& label, const std::vector<double>& x,
                    const std::vector<double>& y, std::size_t stride = 1,
                    const std::string& color = "", double x_lo = -1e300, double x_hi = 1e300);

/// Writing DIR/<name>/: creates the folder, plots, figures.json, report.md.
class Output {
 public:
  Output(const ExperimentOptions& opt, const std::string& name, ExperimentResult& result);
  /// Draws the figure to <dir>/<file> (when plots are on); returns the file name.
  std::string figure(const plot::Figure& fig, const std::string& file);
  void finish(const std::string& report_md);

 private:
  const ExperimentOptions& opt_;
  std::string dir_;
  ExperimentResult& result_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace mimu::exp::detail
