#include "mimu/body/reset.hpp"
#include "mimu/math/units.hpp"

#include <cmath>
#include <numbers>

namespace mimu::body {
double segment_heading(const Quatd& q_segment) {
  const Eigen::Vector3d x = math::rotate<double>(q_segment, Eigen::Vector3d::UnitX());
  return std::atan2(x.y(), x.x());
}

void reset_node_heading(BodyCalibration& cal, std::size_t i, const Quatd& q_sensor,
                        double target_rad) {
  if (i >= cal.segments.size()) throw BodyError("reset_node_heading: segment index out of range");
  const double now = segment_heading(cal.segment_orientation(i, q_sensor));
  cal.segments[i].heading_offset_rad =
      math::wrap_angle(cal.segments[i].heading_offset_rad + target_rad - now);
}

void reset_body_heading(BodyCalibration& cal, const std::vector<Quatd>& q_sensors,
                        std::optional<double> target_rad) {
  if (q_sensors.size() != cal.segments.size())
    throw BodyError("reset_body_heading: one orientation per segment is needed");
  const double target =
      target_rad ? *target_rad : segment_heading(cal.segment_orientation(0, q_sensors[0]));
  for (std::size_t i = 0; i < q_sensors.size(); ++i)
    reset_node_heading(cal, i, q_sensors[i], target);
}

}  // namespace mimu::body
