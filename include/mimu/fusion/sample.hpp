// What a filter consumes per step, and the flags it reports per step.
#pragma once

#include <cmath>
#include <cstdint>

#include "mimu/math/quaternion.hpp"

namespace mimu::fusion {

using math::Quat;
using math::Vec3;

/// One calibrated sample (Eq. 4-6 already applied). The magnetometer may run
/// slower than gyro and accelerometer (1 kHz and 500 Hz on the improved node):
/// has_mag says whether this step carries a magnetometer reading.
template <typename T>
struct ImuSample {
  std::int64_t t_ns = 0;          // monotonic timestamp, nanoseconds
  Vec3<T> gyr = Vec3<T>::Zero();  // rad/s
  Vec3<T> acc = Vec3<T>::Zero();  // m/s^2 (specific force; points up at rest)
  Vec3<T> mag = Vec3<T>::Zero();  // uT (any consistent unit; only direction and norm ratios matter)
  bool has_mag = false;
};

/// Per-update flags, a bit set (x-io Fusion style: what happened this step).
enum SampleFlag : std::uint32_t {
  kFlagNone = 0,
  kFlagBadTime = 1u << 0,       // non-monotonic or absurd time step: sample not used
  kFlagBadGyr = 1u << 1,        // NaN/Inf/out-of-range gyro: sample not used
  kFlagBadAcc = 1u << 2,        // NaN/Inf/out-of-range/zero accelerometer: no tilt correction
  kFlagBadMag = 1u << 3,        // NaN/Inf/out-of-range/zero magnetometer: no heading correction
  kFlagAccUsed = 1u << 4,       // accelerometer correction applied
  kFlagMagUsed = 1u << 5,       // magnetometer correction applied
  kFlagInitialising = 1u << 6,  // inside the initialisation period
  kFlagMagRejected = 1u << 7,   // magnetometer seen as disturbed and not used
  kFlagAccRejected = 1u << 8,   // accelerometer seen as disturbed and not used
  kFlagRest = 1u << 9,          // the sensor is judged at rest
  kFlagMagDisturbedNorm = 1u << 10,        // reason: field norm off the learned reference
  kFlagMagDisturbedDip = 1u << 11,         // reason: dip angle off the learned reference
  kFlagMagDisturbedInnovation = 1u << 12,  // reason: heading innovation too large
};

/// Limits beyond which a reading cannot be real for a body-worn MIMU
/// (MEMS full scales are +-2000 deg/s, +-16 g; the earth field is < 100 uT and
/// a magnet next to the sensor stays well below 5 mT).
template <typename T>
struct InputLimits {
  T max_gyr = T(50);     // rad/s (2865 deg/s)
  T max_acc = T(500);    // m/s^2 (51 g)
  T max_mag = T(5000);   // uT
  T max_dt = T(0.5);     // s: a longer gap is a dropout, not a step to integrate
  int resync_after = 3;  // consecutive bad time steps that mean the clock jumped
};

/// Validates a sample and turns timestamps into a step dt, the same way for
/// every filter. A sample with a bad time step is not used; the time base is
/// kept, so one glitched timestamp costs one sample. After `resync_after`
/// bad steps in a row the clock itself has jumped: the time base moves to it
/// and the filter goes on by itself.
template <typename T>
class InputGate {
 public:
  /// The gate's changing state (a filter keeps it in its own State struct).
  struct State {
    bool have_time = false;
    std::int64_t last_t_ns = 0;
    int bad_time_run = 0;
  };
  struct Result {
    std::uint32_t flags = kFlagNone;
    T dt = T(0);
    bool use_gyr = false;  // gyro usable and dt valid: predict
    bool use_acc = false;
    bool use_mag = false;
    bool first = false;  // first valid sample since reset
  };

  explicit InputGate(InputLimits<T> limits = {}) : limits_(limits) {}
  void reset() { st_ = {}; }
  const InputLimits<T>& limits() const { return limits_; }
  const State& state() const { return st_; }
  void set_state(const State& st) { st_ = st; }

  Result check(const ImuSample<T>& s) { return check(s, st_); }
  /// The same check on a state kept outside the gate.
  Result check(const ImuSample<T>& s, State& st) const {
    Result r;
    // The range comparisons also reject NaN and infinity (a comparison with
    // NaN is false, an infinite component makes the squared norm infinite):
    // no separate finiteness test.
    const T gl = limits_.max_gyr;
    const bool gyr_ok =
        std::abs(s.gyr[0]) <= gl && std::abs(s.gyr[1]) <= gl && std::abs(s.gyr[2]) <= gl;
    // Squared norms against squared limits: the same decisions, no sqrt.
    const T acc_n2 = s.acc.squaredNorm();
    const bool acc_ok = acc_n2 > T(1e-12) && acc_n2 <= limits_.max_acc * limits_.max_acc;
    const T mag_n2 = s.mag.squaredNorm();
    const bool mag_ok = mag_n2 > T(1e-12) && mag_n2 <= limits_.max_mag * limits_.max_mag;
    if (!gyr_ok) r.flags |= kFlagBadGyr;
    if (!acc_ok) r.flags |= kFlagBadAcc;
    if (s.has_mag && !mag_ok) r.flags |= kFlagBadMag;

    if (!st.have_time) {
      r.first = true;
      r.dt = T(0);
    } else {
      const std::int64_t step = s.t_ns - st.last_t_ns;
      r.dt = step_seconds(step);
      if (step <= 0 || r.dt > limits_.max_dt) {
        r.flags |= kFlagBadTime;
        if (++st.bad_time_run >= limits_.resync_after) {
          st.last_t_ns = s.t_ns;  // the clock jumped: follow it from here
          st.bad_time_run = 0;
        }
        return r;
      }
    }
    st.bad_time_run = 0;
    if (!gyr_ok) return r;  // without a gyro reading nothing is predicted or corrected
    st.have_time = true;
    st.last_t_ns = s.t_ns;
    r.use_gyr = true;
    r.use_acc = acc_ok;
    r.use_mag = s.has_mag && mag_ok;
    return r;
  }

 private:
  /// A step in ns as seconds. In float, a step below 2^30 ns (1.07 s) goes
  /// through a 32-bit integer: the conversion and the product are then
  /// single float instructions on a node without a double FPU, instead of
  /// software 64-bit and double arithmetic; the result is within one float
  /// rounding of the double route.
  static T step_seconds(std::int64_t step) {
    if constexpr (sizeof(T) < sizeof(double)) {
      if (step > 0 && step < (std::int64_t{1} << 30))
        return T(static_cast<std::int32_t>(step)) * T(1e-9);
    }
    return T(static_cast<double>(step) * 1e-9);
  }
  InputLimits<T> limits_;
  State st_;
};

}  // namespace mimu::fusion
