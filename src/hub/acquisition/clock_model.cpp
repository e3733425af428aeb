#include "mimu/hub/acquisition/clock_model.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace mimu::hub {
namespace {

struct Line {
  double intercept = 0.0, slope = 0.0;
};

// Least squares through (x, y), centred on the mean x for conditioning.
template <typename Points>
Line fit_line(const Points& pts) {
  Line l;
  if (pts.empty()) return l;
  double mx = 0.0, my = 0.0;
  for (const auto& p : pts) {
    mx += p.x;
    my += p.y;
  }
  const double n = static_cast<double>(pts.size());
  mx /= n;
  my /= n;
  double sxx = 0.0, sxy = 0.0;
  for (const auto& p : pts) {
    sxx += (p.x - mx) * (p.x - mx);
    sxy += (p.x - mx) * (p.y - my);
  }
  l.slope = sxx > 0.0 ? sxy / sxx : 0.0;
  l.intercept = my - l.slope * mx;
  return l;
}

}  // namespace

ClockModel::ClockModel(Options options) : options_(options) {
  if (options_.samples_per_bucket == 0 || options_.buckets < 2) {
    throw std::invalid_argument("ClockModel: samples_per_bucket must be >= 1 and buckets >= 2");
  }
}

void ClockModel::add(std::int64_t remote_ns, std::int64_t local_ns) {
  if (count_ == 0) ref_ = remote_ns;
  ++count_;
  newest_ = std::max(newest_, remote_ns);
  if (count_ == 1) newest_ = remote_ns;
  // Differences in int64 first: both clocks may be near 1e18 ns (epoch time),
  // where a double would already have lost the nanoseconds.
  const Point p{static_cast<double>(remote_ns - ref_), static_cast<double>(local_ns - remote_ns)};
  if (in_current_ == 0 || p.y < current_.y) current_ = p;
  ++in_current_;
  if (in_current_ == options_.samples_per_bucket) {
    minima_.push_back(current_);
    if (minima_.size() > options_.buckets) minima_.pop_front();
    in_current_ = 0;
    refit();
  } else if (minima_.size() < 2) {
    refit();  // early on, every sample may improve the first estimate
  }
}

void ClockModel::refit() {
  if (minima_.size() < 2) {
    // One bucket (or part of one) tells the offset but not the drift: a line
    // through a full bucket's minimum and a partial bucket's (whose minimum
    // is of fewer samples, hence later) would invent a drift.
    const Point& p = minima_.empty() ? current_ : minima_.front();
    Point best = p;
    if (!minima_.empty() && in_current_ > 0 && current_.y < best.y) best = current_;
    slope_ = 0.0;
    intercept_ = best.y;
    rms_ = 0.0;
    return;
  }
  std::vector<Point> pts(minima_.begin(), minima_.end());
  Line l = fit_line(pts);
  // A minimum far *below* the envelope cannot be a delay (delays are never
  // negative): it is a glitch of the remote clock. Reject points below the
  // line by more than 5 robust sigmas (median absolute residual) and refit.
  if (pts.size() >= 5) {
    std::vector<double> res(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i)
      res[i] = std::abs(pts[i].y - (l.intercept + l.slope * pts[i].x));
    std::vector<double> sorted = res;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double mad = sorted[sorted.size() / 2];
    const double limit = 5.0 * 1.4826 * mad + 1.0;  // +1 ns: a perfect fit rejects nothing
    std::vector<Point> kept;
    for (const Point& p : pts)
      if (p.y - (l.intercept + l.slope * p.x) > -limit) kept.push_back(p);
    if (kept.size() >= 2 && kept.size() < pts.size()) {
      pts = std::move(kept);
      l = fit_line(pts);
    }
  }
  intercept_ = l.intercept;
  slope_ = l.slope;
  double ss = 0.0;
  for (const Point& p : pts) {
    const double r = p.y - (intercept_ + slope_ * p.x);
    ss += r * r;
  }
  rms_ = std::sqrt(ss / static_cast<double>(pts.size()));
}

std::int64_t ClockModel::to_local(std::int64_t remote_ns) const {
  if (count_ == 0) return remote_ns;
  const double x = static_cast<double>(remote_ns - ref_);
  return remote_ns + std::llround(intercept_ + slope_ * x);
}

double ClockModel::offset_ns() const {
  return intercept_ + slope_ * static_cast<double>(newest_ - ref_);
}

double ClockModel::drift_ppm() const {
  return slope_ * 1e6;
}

double ClockModel::residual_rms_ns() const {
  return rms_;
}

TimestampUnwrapper::TimestampUnwrapper(unsigned bits, std::int64_t tick_ns)
    : mask_(bits >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << bits) - 1), tick_ns_(tick_ns) {
  if (bits == 0 || bits > 63 || tick_ns <= 0) {
    throw std::invalid_argument("TimestampUnwrapper: bits must be 1..63 and tick_ns > 0");
  }
}

std::int64_t TimestampUnwrapper::unwrap(std::uint64_t raw) {
  raw &= mask_;
  if (!have_last_) {
    have_last_ = true;
    last_ = raw;
    ticks_ = static_cast<std::int64_t>(raw);
    return ticks_ * tick_ns_;
  }
  // Step modulo the counter's range, read as signed: up to half the range
  // forward is progress (possibly across a wrap), more is a step back.
  const std::uint64_t step = (raw - last_) & mask_;
  const std::uint64_t half = (mask_ >> 1) + 1;
  const std::int64_t signed_step =
      step < half ? static_cast<std::int64_t>(step)
                  : static_cast<std::int64_t>(step) - static_cast<std::int64_t>(mask_) - 1;
  ticks_ += signed_step;
  last_ = raw;
  return ticks_ * tick_ns_;
}

}  // namespace mimu::hub
