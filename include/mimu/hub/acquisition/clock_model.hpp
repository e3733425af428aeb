// A remote clock mapped onto the local one: each node's device time
// onto the hub's monotonic clock, and later one hub's clock onto another's.
//
// Every observation pairs a remote timestamp with the local time at which it
// was received. The local time is the remote time mapped through the clock
// relation (offset + drift) plus a transport delay that is never negative and
// jittery with a long upper tail (bus arbitration, scheduling, interrupts).
// A least-squares fit of all points would follow the mean delay and be pulled
// by every late sample; what carries the clock relation is the *lower
// envelope*: the samples that were delayed least. The model therefore keeps a
// sliding window of buckets of consecutive samples, takes each bucket's
// minimum-delay sample, fits a line through those minima (rejecting minima
// that lie implausibly far below the others, e.g. a remote timestamp glitch),
// and refits after every completed bucket. The remaining bias is the expected
// minimum of the delays over a bucket (for exponential jitter of mean m and
// buckets of B samples: m / B).
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>

namespace mimu::hub {

class ClockModel {
 public:
  struct Options {
    std::size_t samples_per_bucket = 32;  // the minimum of this many samples is one envelope point
    std::size_t buckets = 64;             // envelope points in the window (older ones drop out)
  };

  ClockModel() : ClockModel(Options{}) {}
  explicit ClockModel(Options options);

  /// One observation. `remote_ns` must be unwrapped (monotonic) by the caller
  /// (see TimestampUnwrapper); remote and local may differ by any offset.
  void add(std::int64_t remote_ns, std::int64_t local_ns);

  /// The local time of a remote instant. Before the first observation the
  /// clocks are taken as equal; with one envelope point only the offset is
  /// known (drift 0).
  std::int64_t to_local(std::int64_t remote_ns) const;
  /// local - remote at the newest remote time seen, ns.
  double offset_ns() const;
  /// How much faster the local clock runs than the remote one, ppm
  /// (local = remote * (1 + drift) + offset).
  double drift_ppm() const;
  /// RMS of the envelope points about the fitted line, ns.
  double residual_rms_ns() const;
  /// Observations added so far.
  std::size_t count() const { return count_; }

 private:
  struct Point {
    double x;  // remote - ref_, ns
    double y;  // local - remote, ns
  };
  void refit();

  Options options_;
  std::size_t count_ = 0;
  std::int64_t ref_ = 0;      // first remote time: keeps the fit's x small
  std::int64_t newest_ = 0;   // newest remote time seen
  std::deque<Point> minima_;  // completed buckets' minimum-delay points
  Point current_{0.0, 0.0};   // the minimum of the bucket being filled
  std::size_t in_current_ = 0;
  double intercept_ = 0.0;  // y at x = 0
  double slope_ = 0.0;      // dy/dx = drift
  double rms_ = 0.0;
};

/// Unwraps a free-running counter of `bits` bits counting `tick_ns` each
/// (e.g. the daisy-chain frame's 32-bit microsecond timestamp) into
/// monotonic int64 nanoseconds, for ClockModel::add. A step back of more than
/// half the range is taken as a wrap.
class TimestampUnwrapper {
 public:
  TimestampUnwrapper(unsigned bits, std::int64_t tick_ns);
  std::int64_t unwrap(std::uint64_t raw);

 private:
  std::uint64_t mask_;
  std::int64_t tick_ns_;
  bool have_last_ = false;
  std::uint64_t last_ = 0;
  std::int64_t ticks_ = 0;  // unwrapped count of the last value
};

}  // namespace mimu::hub
