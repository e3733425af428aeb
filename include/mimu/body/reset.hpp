// Heading resets, as commercial suits offer them. Each node's filter keeps its
// own heading, which drifts apart from the others' (gyro bias about the
// vertical, magnetic disturbances near the body); a reset, done while the
// subject stands in the reference pose facing forward, turns each segment
// about the ENU vertical so that the headings agree again. The correction is
// stored in the calibration (SegmentCalibration::heading_offset_rad).
#pragma once

#include <optional>
#include <vector>

#include "mimu/body/calibration.hpp"

namespace mimu::body {

/// Heading of a segment: its anterior axis projected on the horizontal, rad
/// from East towards North (atan2(north, east)).
double segment_heading(const Quatd& q_segment);

/// Per-node reset: turns segment i so that its heading becomes target_rad,
/// given its node's current orientation.
void reset_node_heading(BodyCalibration& cal, std::size_t i, const Quatd& q_sensor,
                        double target_rad);

/// Whole-body reset: every segment takes the root segment's heading (or
/// target_rad, when given, which the root takes too). q_sensors in model order.
void reset_body_heading(BodyCalibration& cal, const std::vector<Quatd>& q_sensors,
                        std::optional<double> target_rad = std::nullopt);

}  // namespace mimu::body
