// Tremor/vibration analysis of one node's gyroscope: over a sliding window,
// the dominant frequency in the tremor band (3-12 Hz by default) and the
// power in that band, from a Hann-windowed Goertzel bank (one DFT bin per
// frequency of interest: cheaper than a full FFT for ~40 bins, and exact at
// any frequency step).
//
// Why 1 kHz matters: a MEMS gyro sampled at 100 Hz folds anything above
// 50 Hz (motor, vehicle or tool vibration) back into 0-50 Hz; a 91 Hz
// vibration appears as a 9 Hz "tremor". At 1 kHz the same vibration stays at
// 91 Hz, outside the band, and a real tremor is told apart from it.
#pragma once

#include <cmath>
#include <cstddef>
#include <vector>

namespace mimu_plugin {

struct TremorSettings {
  double window_s = 2.0;  // analysis window (0.5 Hz resolution)
  double hop_s = 0.25;    // a result every hop
  double f_min_hz = 3.0, f_max_hz = 12.0, step_hz = 0.25;
};

struct TremorResult {
  double freq_hz = 0.0;      // dominant frequency in the band
  double power = 0.0;        // (rad/s)^2 in the band, summed over the axes
  double total_power = 0.0;  // (rad/s)^2 of the whole window (variance), summed over axes
  double band_ratio() const { return total_power > 0.0 ? power / total_power : 0.0; }
};

class TremorAnalyser {
 public:
  /// `stagger` (0..1) delays this analyser's results by that fraction of a
  /// hop, so that a chain's nodes do not all compute in the same tick.
  TremorAnalyser(const TremorSettings& s, double rate_hz, double stagger = 0.0)
      : s_(s), rate_(rate_hz) {
    n_ = static_cast<std::size_t>(std::lround(s.window_s * rate_hz));
    if (n_ < 8) n_ = 8;
    hop_ = static_cast<std::size_t>(std::lround(s.hop_s * rate_hz));
    if (hop_ < 1) hop_ = 1;
    since_ = static_cast<std::size_t>(stagger * static_cast<double>(hop_)) % hop_;
    buf_.assign(3 * n_, 0.0);
    hann_.resize(n_);
    const double pi = std::acos(-1.0);
    sum_w2_ = 0.0;
    for (std::size_t i = 0; i < n_; ++i) {
      hann_[i] = 0.5 - 0.5 * std::cos(2.0 * pi * static_cast<double>(i) / static_cast<double>(n_));
      sum_w2_ += hann_[i] * hann_[i];
    }
    for (double f = s.f_min_hz; f <= s.f_max_hz + 1e-9; f += s.step_hz) freqs_.push_back(f);
    x_.resize(n_);
  }

  double rate_hz() const { return rate_; }

  /// Adds one gyroscope sample (rad/s); true when a new result is ready.
  bool add(const double gyr[3]) {
    for (int a = 0; a < 3; ++a) buf_[3 * head_ + static_cast<std::size_t>(a)] = gyr[a];
    head_ = (head_ + 1) % n_;
    if (filled_ < n_) ++filled_;
    // The hop phase runs from the first sample on, so staggered analysers
    // stay staggered; a result needs a full window.
    if (++since_ < hop_) return false;
    since_ = 0;
    if (filled_ < n_) return false;
    compute();
    return true;
  }

  const TremorResult& result() const { return result_; }

 private:
  void compute() {
    const double pi = std::acos(-1.0);
    std::vector<double> power(freqs_.size(), 0.0);
    double total = 0.0;
    for (int a = 0; a < 3; ++a) {
      double mean = 0.0;
      for (std::size_t i = 0; i < n_; ++i) mean += sample(i, a);
      mean /= static_cast<double>(n_);
      for (std::size_t i = 0; i < n_; ++i) {
        const double v = sample(i, a) - mean;
        total += v * v;
        x_[i] = v * hann_[i];
      }
      for (std::size_t k = 0; k < freqs_.size(); ++k) {
        // Goertzel at an arbitrary frequency: |X(f)|^2 of the windowed data.
        const double w = 2.0 * pi * freqs_[k] / rate_;
        const double c = 2.0 * std::cos(w);
        double s1 = 0.0, s2 = 0.0;
        for (std::size_t i = 0; i < n_; ++i) {
          const double s0 = x_[i] + c * s1 - s2;
          s2 = s1;
          s1 = s0;
        }
        power[k] += s1 * s1 + s2 * s2 - c * s1 * s2;
      }
    }
    // One-sided PSD = 2 |X|^2 / (rate * sum w^2), integrated over the band.
    std::size_t best = 0;
    double band = 0.0;
    for (std::size_t k = 0; k < freqs_.size(); ++k) {
      if (power[k] > power[best]) best = k;
      band += 2.0 * power[k] / (rate_ * sum_w2_) * s_.step_hz;
    }
    double f = freqs_[best];
    if (best > 0 && best + 1 < freqs_.size()) {
      // Parabolic interpolation between the neighbouring bins.
      const double l = power[best - 1], m = power[best], r = power[best + 1];
      const double d = l - 2.0 * m + r;
      if (d < 0.0) f += 0.5 * (l - r) / d * s_.step_hz;
    }
    result_.freq_hz = f;
    result_.power = band;
    result_.total_power = total / static_cast<double>(n_);
  }

  // Sample i of the window, oldest first, axis a.
  double sample(std::size_t i, int a) const {
    return buf_[3 * ((head_ + i) % n_) + static_cast<std::size_t>(a)];
  }

  TremorSettings s_;
  double rate_;
  std::size_t n_ = 0, hop_ = 1, head_ = 0, filled_ = 0, since_ = 0;
  std::vector<double> buf_, hann_, x_, freqs_;
  double sum_w2_ = 0.0;
  TremorResult result_;
};

}  // namespace mimu_plugin
