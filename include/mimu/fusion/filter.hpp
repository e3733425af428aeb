// The one small interface every orientation filter implements.
#pragma once

#include <cstdint>

#include "mimu/fusion/sample.hpp"

namespace mimu::fusion {

/// An orientation filter: feed calibrated samples, read the orientation of the
/// sensor relative to ENU. Implementations allocate nothing in update().
template <typename T>
class OrientationFilter {
 public:
  OrientationFilter() = default;
  OrientationFilter(const OrientationFilter&) = default;
  OrientationFilter& operator=(const OrientationFilter&) = default;
  virtual ~OrientationFilter() = default;

  /// Forget the state; the next sample starts the filter again.
  virtual void reset() = 0;
  /// One step. Bad inputs are flagged (see flags()) and never reach the state.
  virtual void update(const ImuSample<T>& sample) = 0;
  /// Orientation of the sensor frame relative to ENU, [w, x, y, z].
  virtual Quat<T> quaternion() const = 0;
  /// SampleFlag bits of the last update.
  virtual std::uint32_t flags() const = 0;
  /// Short name, as used on the command line.
  virtual const char* name() const = 0;
  /// Whether the filter has a usable orientation yet.
  virtual bool initialised() const = 0;
};

}  // namespace mimu::fusion
