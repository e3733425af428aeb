// The one small interface every orientation filter implements.
#pragma once

#include <cstdint>

#include "mimu/fusion/sample.hpp"

namespace mimu::fusion {

/// Receives a filter's internal states and flags by name, the same way for
/// every filter (after x-io Fusion's FusionAhrsGetInternalStates and
/// FusionAhrsGetFlags): a status display, a plot or a binding lists them
/// without knowing which filter it holds. SI units (rad, rad/s, s); a name
/// ends in _rad or _s where that is the unit.
template <typename T>
class StateVisitor {
 public:
  StateVisitor() = default;
  StateVisitor(const StateVisitor&) = default;
  StateVisitor& operator=(const StateVisitor&) = default;
  virtual ~StateVisitor() = default;
  virtual void scalar(const char* name, T value) = 0;
  virtual void vector(const char* name, const Vec3<T>& value) = 0;
  virtual void flag(const char* name, bool value) = 0;
  /// A rows x cols matrix, column-major (Eigen's order).
  virtual void matrix(const char* name, const T* data, int rows, int cols) = 0;
  /// One of a fixed set of named cases.
  virtual void label(const char* name, const char* value) = 0;
};

/// What one run of a filter learned about the sensor and its surroundings
/// that another run over the same recording can start from: the gyro bias
/// with its covariance and the magnetic field's reference norm and dip. An
/// offline backward pass starts from the forward pass's end this way.
template <typename T>
struct LearnedState {
  bool has_bias = false;
  Vec3<T> bias = Vec3<T>::Zero();                         // rad/s, sensor frame
  math::Mat3<T> bias_covariance = math::Mat3<T>::Zero();  // (rad/s)^2
  bool has_mag_reference = false;
  T mag_ref_norm = 0;
  T mag_ref_dip = 0;  // rad
};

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
  /// Every internal state and flag of the last update, by name.
  virtual void visit_internal_states(StateVisitor<T>& visitor) const = 0;
  /// What this run learned (nothing, for a filter that learns nothing).
  virtual LearnedState<T> learned_state() const { return {}; }
  /// Starts from what another run learned; call after reset(), before the
  /// first update. time_reversed: that run went the other way in time, so a
  /// gyro bias changes sign. A filter that learns nothing ignores it.
  virtual void seed(const LearnedState<T>& learned, bool time_reversed) {
    (void)learned;
    (void)time_reversed;
  }
};

}  // namespace mimu::fusion
