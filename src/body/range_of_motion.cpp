#include "mimu/body/range_of_motion.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace mimu::body {
namespace {

// A healthy adult's range (header: sources), before the margin, deg; NaN:
// not checked.
struct AnatomicalRange {
  double min_deg, max_deg;
};
constexpr double kUnchecked = std::numeric_limits<double>::quiet_NaN();
constexpr AnatomicalRange kNone{kUnchecked, kUnchecked};

std::array<AnatomicalRange, 3> anatomical_ranges(JointType type) {
  switch (type) {
    case JointType::kHip:  // extension 30 / flexion 140; abduction 45 / adduction 30; rotation 45
      return {{{-30, 140}, {-45, 30}, {-45, 45}}};
    case JointType::kKnee:  // hyperextension 10 / flexion 155; no free ab/adduction or rotation
      return {{{-10, 155}, {-10, 10}, {-30, 30}}};
    case JointType::kAnkle:  // plantarflexion 65 / dorsiflexion 25; eversion 20 / inversion 35
      return {{{-65, 25}, {-20, 35}, {-30, 30}}};
    case JointType::kElbow:  // hyperextension 10 / flexion 155; supination and pronation 90
      return {{{-10, 155}, kNone, {-90, 90}}};
    case JointType::kWrist:  // extension 70 / flexion 80; radial and ulnar deviation within 30
      return {{{-70, 80}, {-30, 30}, kNone}};
    case JointType::kNeck:  // flexion and extension 45; lateral bending 45; rotation 80
      return {{{-45, 45}, {-45, 45}, {-80, 80}}};
    case JointType::kShoulder:
      return {{kNone, kNone, kNone}};
  }
  return {{kNone, kNone, kNone}};
}

}  // namespace

std::optional<AngleRange> plausible_range(JointType type, int channel) {
  if (channel < 0 || channel > 2) return std::nullopt;
  const AnatomicalRange r = anatomical_ranges(type)[static_cast<std::size_t>(channel)];
  if (std::isnan(r.min_deg)) return std::nullopt;
  return AngleRange{r.min_deg - kRangeOfMotionMarginDeg, r.max_deg + kRangeOfMotionMarginDeg};
}

std::vector<RangeViolation> check_range_of_motion(const BodyModel& model,
                                                  const JointAngleTable& angles) {
  std::vector<RangeViolation> out;
  std::size_t column = 0;  // joint_angle_table: three channels per joint, model order
  const std::size_t n = angles.time_s.size();
  const double dt =
      n > 1 ? (angles.time_s.back() - angles.time_s.front()) / static_cast<double>(n - 1) : 0.0;
  for (int c : model.joints()) {
    const Segment& s = model.segments[static_cast<std::size_t>(c)];
    for (int j = 0; j < 3; ++j, ++column) {
      const auto range = plausible_range(s.joint_type, j);
      if (!range || column >= angles.values.size()) continue;
      const auto& v = angles.values[column];
      RangeViolation r;
      r.channel = angles.channels[column];
      r.range = *range;
      double worst = 0;
      bool outside_before = false;
      for (std::size_t k = 0; k < v.size() && k < n; ++k) {
        // NaN (a gap) is not a violation of the range: it is no value.
        const double beyond = std::max(range->min_deg - v[k], v[k] - range->max_deg);
        const bool outside = beyond > 0;
        if (outside) {
          r.seconds += dt;
          if (!outside_before) {
            if (r.spells == 0) r.first_from_s = angles.time_s[k];
            ++r.spells;
          }
          if (r.spells == 1) r.first_to_s = angles.time_s[k];
          if (beyond > worst) {
            worst = beyond;
            r.extreme_deg = v[k];
            r.extreme_time_s = angles.time_s[k];
          }
        }
        outside_before = outside;
      }
      if (r.spells > 0) out.push_back(r);
    }
  }
  return out;
}

std::string describe(const RangeViolation& v) {
  return fmt::format(
      "{} is outside its plausible range [{:g}, {:g}] deg for {:.2f} s in {} spell{} (the first "
      "{:.2f}-{:.2f} s; extreme {:.1f} deg at {:.2f} s): the sensors did not follow their "
      "segments there (soft tissue, a slipped strap, a push) or their calibration is wrong",
      v.channel, v.range.min_deg, v.range.max_deg, v.seconds, v.spells, v.spells == 1 ? "" : "s",
      v.first_from_s, v.first_to_s, v.extreme_deg, v.extreme_time_s);
}

}  // namespace mimu::body
