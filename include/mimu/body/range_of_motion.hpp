// Plausibility of joint angles against the human range of motion: a joint
// angle beyond what a healthy joint reaches says that the sensors did not
// follow their segments there (soft tissue, a strap that slipped, a sensor
// pushed by a chair) or that the calibration is wrong. The angle maths
// cannot tell; the range can, so the body commands name every such spell
// instead of writing it out silently.
//
// The ranges are the upper ends of healthy adults' range of motion, rounded
// outward: knee, hip, ankle and elbow from Soucie, Wang, Forsyth, Funk,
// Denny, Roach, Boone, "Range of motion measurements: reference values and a
// database for comparison studies", Haemophilia 17(3):500-507 (2011),
// doi:10.1111/j.1365-2516.2010.02399.x (goniometer measurements of 674
// healthy subjects); hip ab/adduction and rotation, ankle inversion, wrist
// and neck from the American Academy of Orthopaedic Surgeons' "Joint Motion:
// Method of Measuring and Recording" (1965). The knee's ab/adduction and
// axial rotation are not free movements: their ranges are the few degrees of
// gait (and of a bent knee's axial play). Each range is then widened by
// kRangeOfMotionMarginDeg for what sensor-to-segment calibration and
// filters get wrong on a real person, so that only gross errors are named.
// The shoulder (its ZXY angles are singular near the arm raised sideways),
// the carrying angle (an anatomical constant, not a movement) and the
// wrist's axial rotation (its zero is the forearm's pronation convention)
// are not checked.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mimu/body/orientation_table.hpp"
#include "mimu/body/skeleton.hpp"

namespace mimu::body {

/// The error that a body calibration and orientation filters make on a real
/// person, allowed for beyond the anatomical range, deg.
inline constexpr double kRangeOfMotionMarginDeg = 15.0;

/// A joint channel's plausible range in mimu's sign conventions
/// (joint_angles.hpp), margin included, deg.
struct AngleRange {
  double min_deg = 0, max_deg = 0;
};

/// The plausible range of channel (0-2, joint_channel_names order) of a
/// joint type; nothing for a channel that is not checked.
std::optional<AngleRange> plausible_range(JointType type, int channel);

/// One channel's samples outside its plausible range over a recording.
struct RangeViolation {
  std::string channel;      // "elbow_r.flexion"
  AngleRange range;         // what it was checked against
  double seconds = 0;       // total time outside
  std::size_t spells = 0;   // separate stretches outside
  double first_from_s = 0;  // the first stretch, file time
  double first_to_s = 0;
  double extreme_deg = 0;     // the value furthest outside
  double extreme_time_s = 0;  // and when
};

/// Every checked channel of the table (joint_angle_table(model, ...)) with
/// at least one sample outside its range, in channel order.
std::vector<RangeViolation> check_range_of_motion(const BodyModel& model,
                                                  const JointAngleTable& angles);

/// One line for a warning, naming the channel, the range, how long, where
/// first and the extreme value, and what it means.
std::string describe(const RangeViolation& v);

}  // namespace mimu::body
