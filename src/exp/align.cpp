#include "mimu/exp/align.hpp"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "mimu/math/quaternion.hpp"
#include "mimu/math/units.hpp"

namespace mimu::exp {
namespace {

using Eigen::Vector3d;
using Eigen::Vector4d;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

Vector4d qmul(const Vector4d& a, const Vector4d& b) {
  return math::quat_multiply<double>(a, b);
}
Vector4d qconj(const Vector4d& q) {
  return math::quat_conjugate<double>(q);
}

/// Spherical interpolation from a (u = 0) to b (u = 1), the shorter way.
Vector4d slerp(const Vector4d& a, Vector4d b, double u) {
  if (a.dot(b) < 0) b = -b;
  const Vector3d rv = math::quat_to_rotation_vector<double>(qmul(qconj(a), b));
  return math::quat_normalized<double>(
      qmul(a, math::quat_from_rotation_vector<double>(Vector3d(rv * u))));
}

/// Index i with t[i] <= s < t[i + 1] on a near-uniform grid (start from the
/// uniform guess, then walk); false outside [t.front(), t.back()].
bool bracket(const std::vector<double>& t, double period, double s, std::size_t& i) {
  if (t.size() < 2 || !(s >= t.front() && s <= t.back())) return false;
  i = static_cast<std::size_t>(
      std::clamp((s - t.front()) / period, 0.0, static_cast<double>(t.size() - 2)));
  while (i > 0 && t[i] > s) --i;
  while (i + 2 < t.size() && t[i + 1] <= s) ++i;
  return true;
}

/// The IMU side: calibrated readings on its time base (s from its first
/// sample).
struct ImuSide {
  std::vector<double> t;
  std::vector<Vector3d> gyr, acc, mag;
  std::vector<double> rate_smooth;  // |w| averaged over 0.1 s, for rest detection
  double period = 0;

  ImuSide(const io::Recording& rec, const AlignOptions& opt) {
    const std::size_t n = rec.size();
    if (n < 10 || rec.time_ns.size() != n || rec.acc.size() != n || rec.mag.size() != n)
      throw std::invalid_argument(
          fmt::format("{}: the IMU recording needs >= 10 samples with time, gyr, acc and mag each",
                      rec.source.empty() ? "IMU" : rec.source));
    t.resize(n);
    gyr.resize(n);
    acc.resize(n);
    mag.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      t[i] = static_cast<double>(rec.time_ns[i] - rec.time_ns[0]) * 1e-9;
      gyr[i] = opt.calibration ? opt.calibration->gyr.apply(rec.gyr[i]) : rec.gyr[i];
      acc[i] = opt.calibration ? opt.calibration->acc.apply(rec.acc[i]) : rec.acc[i];
      mag[i] = opt.calibration ? opt.calibration->mag.apply(rec.mag[i]) : rec.mag[i];
    }
    period = (t.back() - t.front()) / static_cast<double>(n - 1);
    if (!(period > 0))
      throw std::invalid_argument(fmt::format("{}: IMU timestamps do not advance", rec.source));
    // Centred moving average by prefix sums.
    const auto half = static_cast<std::size_t>(std::max(1.0, 0.05 / period));
    std::vector<double> prefix(n + 1, 0.0);
    for (std::size_t i = 0; i < n; ++i)
      prefix[i + 1] = prefix[i] + (gyr[i].allFinite() ? gyr[i].norm() : 1e3);
    rate_smooth.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t a = i >= half ? i - half : 0, b = std::min(n, i + half + 1);
      rate_smooth[i] = (prefix[b] - prefix[a]) / static_cast<double>(b - a);
    }
  }

  bool gyr_at(double s, Vector3d& out) const {
    std::size_t i;
    if (!bracket(t, period, s, i)) return false;
    const double h = t[i + 1] - t[i];
    const double u = h > 0 ? (s - t[i]) / h : 0.0;
    out = (1 - u) * gyr[i] + u * gyr[i + 1];
    return out.allFinite();
  }
};

/// The optical side: frame times relative to the IMU's first sample (but on
/// the optical clock), and body rates from consecutive frames.
struct OpticalSide {
  std::vector<double> t;
  const std::vector<Vector4d>* q = nullptr;
  double period = 0, max_gap = 0;
  std::vector<double> mid_t, mid_norm;  // rates at frame midpoints
  std::vector<Vector3d> mid_w;          // marker-frame body rate, rad/s

  OpticalSide(const sim::OpticalTrack& o, std::int64_t imu_t0_ns, double gap_factor) {
    if (o.size() < 10 || o.quat.size() != o.size())
      throw std::invalid_argument(fmt::format(
          "optical track: needs >= 10 frames with a quaternion each (has {} times, {} quats)",
          o.size(), o.quat.size()));
    q = &o.quat;
    t.resize(o.size());
    for (std::size_t k = 0; k < o.size(); ++k)
      t[k] = static_cast<double>(o.time_ns[k] - imu_t0_ns) * 1e-9;
    // The nominal period is the median spacing: robust to dropped frames.
    std::vector<double> d;
    for (std::size_t k = 1; k < t.size(); ++k) d.push_back(t[k] - t[k - 1]);
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    period = d[d.size() / 2];
    if (!(period > 0)) throw std::invalid_argument("optical track: timestamps do not advance");
    max_gap = gap_factor * period;
    for (std::size_t k = 0; k + 1 < t.size(); ++k) {
      const double dt = t[k + 1] - t[k];
      if (!(dt > 0) || dt > max_gap || !o.quat[k].allFinite() || !o.quat[k + 1].allFinite())
        continue;
      // The rotation between two frames over their spacing is the mean body
      // rate over the interval: it belongs to the midpoint (half a frame of
      // bias otherwise, 4 ms at 120 Hz).
      const Vector3d w =
          math::quat_to_rotation_vector<double>(qmul(qconj(o.quat[k]), o.quat[k + 1])) / dt;
      mid_t.push_back(0.5 * (t[k] + t[k + 1]));
      mid_w.push_back(w);
      mid_norm.push_back(w.norm());
    }
    if (mid_t.size() < 10)
      throw std::invalid_argument("optical track: fewer than 10 pairs of consecutive frames");
  }

  /// q_OM at optical time s by slerp; false when occluded or in a gap.
  bool quat_at(double s, Vector4d& out) const {
    std::size_t k;
    if (!bracket(t, period, s, k)) return false;
    const Vector4d& a = (*q)[k];
    const Vector4d& b = (*q)[k + 1];
    const double h = t[k + 1] - t[k];
    if (!(h > 0) || h > max_gap || !a.allFinite() || !b.allFinite()) return false;
    out = slerp(a, b, (s - t[k]) / h);
    return true;
  }
};

/// Pearson correlation of optical rate norms with the IMU's at t - offset.
/// The offset searches call this about a thousand times per alignment over
/// every optical frame, so it walks the IMU samples once (the query times
/// increase with the frames) and interpolates in scalars: the same
/// arithmetic as `ImuSide::gyr_at`, without its per-call search.
double rate_correlation(const ImuSide& imu, const OpticalSide& o, double offset) {
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  std::size_t n = 0;
  const std::vector<double>& t = imu.t;
  const std::size_t last = t.size() - 2;
  std::size_t i = 0;
  for (std::size_t j = 0; j < o.mid_t.size(); ++j) {
    const double s = o.mid_t[j] - offset;
    if (!(s >= t.front() && s <= t.back())) continue;
    while (i < last && t[i + 1] <= s) ++i;
    const double h = t[i + 1] - t[i];
    const double u = h > 0 ? (s - t[i]) / h : 0.0;
    const Vector3d& a = imu.gyr[i];
    const Vector3d& b = imu.gyr[i + 1];
    const double wx = (1 - u) * a.x() + u * b.x();
    const double wy = (1 - u) * a.y() + u * b.y();
    const double wz = (1 - u) * a.z() + u * b.z();
    if (!std::isfinite(wx) || !std::isfinite(wy) || !std::isfinite(wz)) continue;
    const double x = o.mid_norm[j], y = std::sqrt(wx * wx + wy * wy + wz * wz);
    sx += x;
    sy += y;
    sxx += x * x;
    syy += y * y;
    sxy += x * y;
    ++n;
  }
  if (n < 50) return -1.0;
  const double nn = static_cast<double>(n);
  const double vx = sxx - sx * sx / nn, vy = syy - sy * sy / nn;
  if (!(vx > 0) || !(vy > 0)) return -1.0;
  return (sxy - sx * sy / nn) / std::sqrt(vx * vy);
}

/// Best offset on a grid of `step` over [lo, hi], refined by a parabola
/// through the peak and its neighbours.
double search_offset(const ImuSide& imu, const OpticalSide& o, double lo, double hi, double step,
                     double& best_corr, std::vector<double>* lags = nullptr,
                     std::vector<double>* corrs = nullptr) {
  const auto steps = static_cast<std::size_t>(std::ceil((hi - lo) / step));
  std::vector<double> c(steps + 1);
  std::size_t best = 0;
  for (std::size_t i = 0; i <= steps; ++i) {
    c[i] = rate_correlation(imu, o, lo + static_cast<double>(i) * step);
    if (c[i] > c[best]) best = i;
    if (lags) lags->push_back(lo + static_cast<double>(i) * step);
    if (corrs) corrs->push_back(c[i]);
  }
  best_corr = c[best];
  double off = lo + static_cast<double>(best) * step;
  if (best > 0 && best < steps) {
    const double a = c[best - 1], b = c[best], d = c[best + 1];
    const double den = a - 2 * b + d;
    if (den < 0) off += step * std::clamp(0.5 * (a - d) / den, -0.5, 0.5);
  }
  return off;
}

}  // namespace

sim::OpticalTrack read_optical_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw io::IoError(fmt::format("{}: cannot open the optical track", path));
  std::string line;
  auto trim = [](std::string s) {
    while (!s.empty() && (s.back() == '\r' || s.back() == ' ')) s.pop_back();
    return s;
  };
  if (!std::getline(in, line) || trim(line) != "time_ns,qw,qx,qy,qz")
    throw io::IoError(fmt::format(
        "{}: line 1: expected the header 'time_ns,qw,qx,qy,qz', found '{}'", path, trim(line)));
  static const char* cols[] = {"time_ns", "qw", "qx", "qy", "qz"};
  sim::OpticalTrack tr;
  std::size_t lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    line = trim(line);
    if (line.empty()) continue;
    std::size_t pos = 0;
    double v[5];
    std::int64_t t_ns = 0;
    for (int c = 0; c < 5; ++c) {
      const std::size_t end = line.find(',', pos);
      if ((c < 4) == (end == std::string::npos))
        throw io::IoError(
            fmt::format("{}: line {}: expected 5 comma-separated columns", path, lineno));
      const std::string field = line.substr(pos, end == std::string::npos ? end : end - pos);
      char* stop = nullptr;
      if (c == 0) {
        t_ns = std::strtoll(field.c_str(), &stop, 10);
      } else {
        v[c] = std::strtod(field.c_str(), &stop);
      }
      if (field.empty() || stop != field.c_str() + field.size())
        throw io::IoError(fmt::format("{}: line {}: column {}: '{}' is not {}", path, lineno,
                                      cols[c], field,
                                      c == 0 ? "an integer (ns)" : "a number (or nan)"));
      pos = end + 1;
    }
    if (!tr.time_ns.empty() && t_ns <= tr.time_ns.back())
      throw io::IoError(
          fmt::format("{}: line {}: column time_ns: {} does not increase", path, lineno, t_ns));
    tr.time_ns.push_back(t_ns);
    tr.quat.emplace_back(v[1], v[2], v[3], v[4]);
  }
  if (tr.time_ns.size() < 2) throw io::IoError(fmt::format("{}: fewer than 2 frames", path));
  tr.rate_hz = 1e9 * static_cast<double>(tr.size() - 1) /
               static_cast<double>(tr.time_ns.back() - tr.time_ns.front());
  return tr;
}

void write_optical_csv(const std::string& path, const sim::OpticalTrack& track) {
  std::ofstream f(path);
  if (!f) throw io::IoError(fmt::format("{}: cannot write the optical track", path));
  f << "time_ns,qw,qx,qy,qz\n";
  for (std::size_t k = 0; k < track.size(); ++k) {
    const Vector4d& q = track.quat[k];
    if (q.allFinite())
      f << fmt::format("{},{:.9f},{:.9f},{:.9f},{:.9f}\n", track.time_ns[k], q[0], q[1], q[2],
                       q[3]);
    else
      f << track.time_ns[k] << ",nan,nan,nan,nan\n";
  }
  if (!f) throw io::IoError(fmt::format("{}: write failed", path));
}

sim::OpticalTrack drop_glitch_frames(const sim::OpticalTrack& track, double glitch_deg,
                                     double max_gap_factor, std::size_t* dropped) {
  sim::OpticalTrack out = track;
  std::size_t n = 0;
  const std::size_t size = track.size();
  if (size < 8) {
    if (dropped) *dropped = 0;
    return out;
  }
  std::vector<double> d;
  for (std::size_t k = 1; k < size; ++k)
    d.push_back(static_cast<double>(track.time_ns[k] - track.time_ns[k - 1]));
  std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
  const double max_gap = max_gap_factor * 3.0 * d[d.size() / 2];
  // The deviation of frame k from the slerp of frames k - h and k + h (NaN
  // when one is missing or too far): a real motion is smooth over a few
  // frames, a marker swap or flip is not.
  auto deviation = [&](std::size_t k, std::size_t h) {
    if (k < h || k + h >= size) return kNan;
    const Vector4d &a = track.quat[k - h], &b = track.quat[k + h], &q = track.quat[k];
    if (!a.allFinite() || !b.allFinite() || !q.allFinite()) return kNan;
    const auto ta = track.time_ns[k - h], tb = track.time_ns[k + h];
    if (static_cast<double>(tb - ta) > max_gap) return kNan;
    const double u = static_cast<double>(track.time_ns[k] - ta) /
                     static_cast<double>(std::max<std::int64_t>(tb - ta, 1));
    return math::quat_angle_between<double>(slerp(a, b, u), q) / math::kRadPerDeg;
  };
  for (std::size_t k = 0; k < size; ++k) {
    if (!track.quat[k].allFinite()) continue;
    const double d1 = deviation(k, 1), d3 = deviation(k, 3);
    // A frame without both checks (edges, next to occlusions) is judged by
    // the one it has.
    const bool bad1 = std::isnan(d1) || d1 > glitch_deg, bad3 = std::isnan(d3) || d3 > glitch_deg;
    if ((std::isnan(d1) && std::isnan(d3)) || !bad1 || !bad3) continue;
    out.quat[k].setConstant(kNan);
    ++n;
  }
  if (dropped) *dropped = n;
  return out;
}

std::vector<std::string> alignment_quality_failures(const AlignResult& r, const AlignOptions& opt) {
  std::vector<std::string> f;
  if (r.correlation < opt.min_correlation)
    f.push_back(fmt::format("rate-norm correlation {:.3f} is below {:.2f}", r.correlation,
                            opt.min_correlation));
  if (r.relative_residual > opt.max_relative_residual)
    f.push_back(fmt::format(
        "rate residual {:.1f} deg/s is {:.0f} % of the rms rate (limit {:.0f} %)",
        r.rate_residual_dps, 100 * r.relative_residual, 100 * opt.max_relative_residual));
  const auto total = static_cast<double>(r.rate_samples + r.trimmed_pairs);
  if (total > 0 && static_cast<double>(r.trimmed_pairs) > opt.max_trimmed_share * total)
    f.push_back(fmt::format("robust fitting trimmed {} of {} rate pairs (limit {:.0f} %)",
                            r.trimmed_pairs, r.rate_samples + r.trimmed_pairs,
                            100 * opt.max_trimmed_share));
  return f;
}

AlignResult estimate_alignment(const io::Recording& rec, const sim::OpticalTrack& optical_in,
                               const AlignOptions& opt) {
  AlignResult r;
  r.cleaned = opt.robust ? drop_glitch_frames(optical_in, opt.glitch_deg, opt.max_gap_factor,
                                              &r.glitch_frames)
                         : optical_in;
  const sim::OpticalTrack& optical = r.cleaned;
  const ImuSide imu(rec, opt);
  const OpticalSide o(optical, rec.time_ns.front(), opt.max_gap_factor);

  // 1. Clock offset: coarse grid over +-max_offset, then a fine one around
  // the peak, each refined by a parabola.
  const double coarse = std::max(imu.period, std::min(0.004, 0.5 * o.period));
  double corr = -1;
  double off = search_offset(imu, o, -opt.max_offset_s, opt.max_offset_s, coarse, corr, &r.lag_s,
                             &r.lag_correlation);
  if (!(corr > 0.3))
    throw std::invalid_argument(fmt::format(
        "{}: the angular-rate norms of IMU and optical track do not correlate within +-{} s "
        "(fit quality: rate-norm correlation {:.3f}); is there movement in both, and do they "
        "overlap?{}",
        rec.source.empty() ? "IMU" : rec.source, opt.max_offset_s, corr,
        opt.robust ? "" : " Glitch frames in the optical track? try robust fitting (--robust)"));
  const double fine = imu.period / 20.0;
  off = search_offset(imu, o, off - 2 * coarse, off + 2 * coarse, fine, corr);
  r.time_offset_s = off;
  r.correlation = corr;

  // 2. X = q_SM from the body rates: w_S = R(X) w_M (Kabsch).
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  std::vector<std::pair<Vector3d, Vector3d>> pairs;
  Vector3d ws;
  for (std::size_t j = 0; j < o.mid_t.size(); ++j) {
    if (o.mid_norm[j] < opt.min_rate_dps * math::kRadPerDeg) continue;
    if (!imu.gyr_at(o.mid_t[j] - off, ws)) continue;
    h += o.mid_w[j] * ws.transpose();
    pairs.emplace_back(o.mid_w[j], ws);
  }
  if (pairs.size() < 20)
    throw std::invalid_argument(fmt::format(
        "{}: only {} optical frames with |w| > {} deg/s: not enough motion for the hand-eye "
        "rotation",
        rec.source.empty() ? "IMU" : rec.source, pairs.size(), opt.min_rate_dps));
  auto kabsch = [](const Eigen::Matrix3d& hh) {
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(hh, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
    return Eigen::Matrix3d(svd.matrixV() * d * svd.matrixU().transpose());
  };
  Eigen::Matrix3d rx = kabsch(h);
  if (opt.robust) {
    // Trimmed refits: pairs whose residual is far above the median are
    // glitches the frame check missed (longer swaps); X from the rest.
    for (int round = 0; round < 3; ++round) {
      std::vector<double> res;
      for (const auto& [wm, w] : pairs) res.push_back((w - rx * wm).norm());
      std::vector<double> sorted = res;
      std::nth_element(sorted.begin(),
                       sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                       sorted.end());
      const double cut =
          opt.trim_factor * sorted[sorted.size() / 2] + opt.trim_floor_dps * math::kRadPerDeg;
      std::vector<std::pair<Vector3d, Vector3d>> kept;
      Eigen::Matrix3d hk = Eigen::Matrix3d::Zero();
      for (std::size_t i = 0; i < pairs.size(); ++i)
        if (res[i] <= cut) {
          kept.push_back(pairs[i]);
          hk += pairs[i].first * pairs[i].second.transpose();
        }
      if (kept.size() < 20 || kept.size() == pairs.size()) break;
      r.trimmed_pairs += pairs.size() - kept.size();
      pairs = std::move(kept);
      rx = kabsch(hk);
    }
  }
  r.sensor_from_marker = math::quat_from_rotation_matrix<double>(rx);
  double res2 = 0, w2 = 0;
  for (const auto& [wm, w] : pairs) {
    res2 += (w - rx * wm).squaredNorm();
    w2 += w.squaredNorm();
  }
  r.rate_residual_dps = std::sqrt(res2 / static_cast<double>(pairs.size())) / math::kRadPerDeg;
  r.relative_residual = w2 > 0 ? std::sqrt(res2 / w2) : 0.0;
  r.rate_samples = pairs.size();

  // 3. Y = q_OE from up (specific force at rest) and north (horizontal field
  // during the initial rest), both carried into the optical world.
  const Vector4d x_conj = qconj(r.sensor_from_marker);
  auto q_os_at = [&](std::size_t i, Vector4d& q_os) {
    Vector4d q_om;
    if (!o.quat_at(imu.t[i] + off, q_om)) return false;
    q_os = qmul(q_om, x_conj);
    return true;
  };
  std::vector<double> acc_norms;
  for (std::size_t i = 0; i < imu.t.size(); ++i)
    if (imu.rate_smooth[i] < opt.rest_rate_dps * math::kRadPerDeg && imu.acc[i].allFinite())
      acc_norms.push_back(imu.acc[i].norm());
  if (acc_norms.size() < 10)
    throw std::invalid_argument(fmt::format("{}: no rest (|w| < {} deg/s) to take 'up' from",
                                            rec.source.empty() ? "IMU" : rec.source,
                                            opt.rest_rate_dps));
  std::nth_element(acc_norms.begin(),
                   acc_norms.begin() + static_cast<std::ptrdiff_t>(acc_norms.size() / 2),
                   acc_norms.end());
  const double g = acc_norms[acc_norms.size() / 2];
  Vector3d up = Vector3d::Zero();
  Vector4d q_os;
  for (std::size_t i = 0; i < imu.t.size(); ++i) {
    if (imu.rate_smooth[i] >= opt.rest_rate_dps * math::kRadPerDeg || !imu.acc[i].allFinite())
      continue;
    if (std::abs(imu.acc[i].norm() - g) > 0.02 * g || !q_os_at(i, q_os)) continue;
    up += math::rotate<double>(q_os, Vector3d(imu.acc[i].normalized()));
    ++r.rest_samples;
  }
  if (r.rest_samples < 10)
    throw std::invalid_argument(
        fmt::format("{}: fewer than 10 rest samples with an optical frame", rec.source));
  up.normalize();

  // North where the filters take their heading from: the initial rest (the
  // first run of rest samples); all rests if the recording starts moving.
  auto heading_sum = [&](bool initial_only) {
    std::vector<std::size_t> idx;
    std::vector<double> norms;
    for (std::size_t i = 0; i < imu.t.size(); ++i) {
      const bool rest = imu.rate_smooth[i] < opt.rest_rate_dps * math::kRadPerDeg;
      if (!rest && initial_only) break;
      if (!rest || !imu.mag[i].allFinite()) continue;
      idx.push_back(i);
      norms.push_back(imu.mag[i].norm());
    }
    Vector3d m = Vector3d::Zero();
    std::size_t count = 0;
    if (idx.size() < 10) return std::make_pair(m, count);
    std::vector<double> sorted = norms;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double med = sorted[sorted.size() / 2];
    for (std::size_t k = 0; k < idx.size(); ++k) {
      // A disturbed reading (magnet, steel) changes the norm: skip it.
      if (std::abs(norms[k] - med) > 0.05 * med || !q_os_at(idx[k], q_os)) continue;
      m += math::rotate<double>(q_os, Vector3d(imu.mag[idx[k]].normalized()));
      ++count;
    }
    return std::make_pair(m, count);
  };
  auto [m, count] = heading_sum(true);
  if (count < 10) std::tie(m, count) = heading_sum(false);
  if (count < 10)
    throw std::invalid_argument(
        fmt::format("{}: fewer than 10 magnetometer samples at rest with an optical frame (north)",
                    rec.source.empty() ? "IMU" : rec.source));
  r.heading_samples = count;
  Vector3d north = m - m.dot(up) * up;
  if (north.norm() < 1e-6 * m.norm())
    throw std::invalid_argument("the magnetic field is vertical: no north to align to");
  north.normalize();
  const Vector3d east = north.cross(up);
  Eigen::Matrix3d ry;
  ry.col(0) = east;
  ry.col(1) = north;
  ry.col(2) = up;
  r.world_from_enu = math::quat_from_rotation_matrix<double>(ry);
  return r;
}

std::vector<Eigen::Vector4d> resample_reference(const io::Recording& imu,
                                                const sim::OpticalTrack& optical,
                                                const AlignResult& a, double max_gap_factor) {
  const OpticalSide o(optical, imu.time_ns.front(), max_gap_factor);
  const Vector4d y_conj = qconj(a.world_from_enu), x_conj = qconj(a.sensor_from_marker);
  std::vector<Vector4d> out(imu.size(), Vector4d::Constant(kNan));
  Vector4d q_om;
  for (std::size_t i = 0; i < imu.size(); ++i) {
    const double t = static_cast<double>(imu.time_ns[i] - imu.time_ns.front()) * 1e-9;
    if (!o.quat_at(t + a.time_offset_s, q_om)) continue;
    Vector4d q = math::quat_normalized<double>(qmul(qmul(y_conj, q_om), x_conj));
    if (q[0] < 0) q = -q;
    out[i] = q;
  }
  return out;
}

io::Recording aligned_recording(const io::Recording& imu, const sim::OpticalTrack& optical,
                                const AlignResult& a, double max_gap_factor) {
  io::Recording r = imu;
  r.ref_quat = resample_reference(imu, optical, a, max_gap_factor);
  return r;
}

}  // namespace mimu::exp
