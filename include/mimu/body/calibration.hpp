// Sensor-to-segment calibration: where each segment's ISB frame sits in its
// node's sensor frame.
//
// Static (N-pose): while the subject stands still, gravity gives each
// segment's superior axis in its node's frame (the mean accelerometer
// direction), and every segment faces the same way: the subject's forward
// direction, taken as the mean over all nodes of the nominal anterior axis
// (the model's node_axes) in ENU, brought into each node's frame through its
// fused orientation. Like a commercial suit it relies on the nodes' headings
// agreeing (one magnetic frame), and on the nominal strapping only through
// that mean.
//
// Functional: during hinge movements (hip flexion swings, squats, knee bends)
// the angular velocity of a segment relative to its neighbour turns about the
// joint's flexion axis, which is each segment's medio-lateral z axis. Its
// principal direction (largest eigenvector of sum w w^T over the window,
// hips, knees, ankles and elbows pooled per segment) replaces z; the static
// superior axis is then made orthogonal to it, and x = y x z. Segments with
// too little relative motion keep their static frame.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mimu/body/node_series.hpp"
#include "mimu/body/skeleton.hpp"

namespace mimu::body {

using Quatd = math::Quat<double>;

struct TimeWindow {
  double from_s = 0, to_s = 0;
};

struct SegmentCalibration {
  std::string segment, node;
  /// Segment frame in the sensor frame: q_segment = q_heading (x) q_sensor
  /// (x) q_segment_in_sensor (all to ENU).
  Quatd q_segment_in_sensor = Quatd(1, 0, 0, 0);
  /// Heading reset (reset.hpp): a rotation about the ENU vertical applied on
  /// the left of the segment's orientation, rad.
  double heading_offset_rad = 0;
  bool functional = false;         // z from the functional movements
  double functional_share = 0;     // eigenvalue share of the principal axis (1: a pure hinge)
  double functional_rate_dps = 0;  // RMS relative rate over the window
};

struct BodyCalibration {
  std::string model;
  std::string method = "static";  // "static" or "static+functional"
  TimeWindow static_window;
  std::optional<TimeWindow> functional_window;
  std::vector<SegmentCalibration> segments;  // model order

  /// Orientation of segment `i` from its node's orientation.
  Quatd segment_orientation(std::size_t i, const Quatd& q_sensor) const;
};

/// The nodes of the model's segments among `nodes`, in model order;
/// BodyError naming the missing node otherwise.
std::vector<const NodeSeries*> match_nodes(const BodyModel& model,
                                           const std::vector<NodeSeries>& nodes);

/// Static N-pose calibration over the window (seconds of each node's
/// time_s). `nodes` in model order (match_nodes).
BodyCalibration calibrate_static(const BodyModel& model,
                                 const std::vector<const NodeSeries*>& nodes, TimeWindow window);

/// Refines `cal` with the functional movements in `window`; the static
/// window's mean gyro reading is taken as each node's bias.
void calibrate_functional(const BodyModel& model, const std::vector<const NodeSeries*>& nodes,
                          TimeWindow window, BodyCalibration& cal);

nlohmann::json to_json(const BodyCalibration& cal);
/// Parses a calibration document; BodyError "<source>: field '<path>': ...".
/// With a model, checks that it is that model's calibration.
BodyCalibration calibration_from_json(const nlohmann::json& j, const std::string& source,
                                      const BodyModel* model = nullptr);
void write_body_calibration(const std::string& path, const BodyCalibration& cal);
BodyCalibration read_body_calibration(const std::string& path, const BodyModel* model = nullptr);

}  // namespace mimu::body
