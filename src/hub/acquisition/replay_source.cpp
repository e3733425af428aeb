#include "mimu/hub/acquisition/replay_source.hpp"

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/io/readers.hpp"

namespace mimu::hub {

namespace {
// The decimation factor that turns `base` into `hz`, or 0 when there is none.
std::size_t decimation(double base, double hz) {
  if (!(hz > 0) || hz > base) return 0;
  const double f = base / hz;
  const double r = std::round(f);
  return std::abs(f - r) < 1e-6 ? static_cast<std::size_t>(r) : 0;
}
}  // namespace

ReplaySource::ReplaySource(const ReplayOptions& opt) : rate_(0.0), loop_(opt.loop) {
  if (opt.files.empty()) throw std::invalid_argument("replay: no recording given");
  for (const auto& f : opt.files) {
    recs_.push_back(io::read_recording(f));
    const io::Recording& r = recs_.back();
    if (r.size() < 2) throw io::IoError(f + ": fewer than 2 samples, nothing to replay");
    if (r.sampling_rate_hz <= 0) throw io::IoError(f + ": no sampling rate");
    if (base_rate_ == 0) base_rate_ = r.sampling_rate_hz;
    if (std::abs(r.sampling_rate_hz - base_rate_) > 1e-6 * base_rate_)
      throw std::invalid_argument(f + ": rate " + std::to_string(r.sampling_rate_hz) +
                                  " Hz differs from the first file's " +
                                  std::to_string(base_rate_) + " Hz");
    length_ = length_ == 0 ? r.size() : std::min(length_, r.size());
    NodeInfo ni;
    ni.name = std::filesystem::path(f).stem().string();
    ni.model = "replay";
    ni.serial = "replay-" + std::to_string(recs_.size() - 1);
    info_.push_back(ni);
  }
  counters_.assign(recs_.size(), 0);
  rate_.store(base_rate_);
}

bool ReplaySource::supports_rate(double hz) const {
  return decimation(base_rate_, hz) > 0;
}

void ReplaySource::set_rate(double hz) {
  if (!supports_rate(hz))
    throw std::invalid_argument("replay: " + std::to_string(hz) +
                                " Hz is not an integer fraction of the recording's rate");
  rate_.store(hz);
}

bool ReplaySource::read_tick(std::uint64_t, std::vector<RawNodeSample>& out) {
  if (position_ >= length_) {
    if (!loop_) return false;
    loop_offset_ns_ += recs_.front().time_ns[length_ - 1] - recs_.front().time_ns[0] +
                       static_cast<std::int64_t>(1e9 / base_rate_);
    position_ = 0;
  }
  out.resize(recs_.size());
  const std::int64_t now = hub_now_ns();
  for (std::size_t i = 0; i < recs_.size(); ++i) {
    const io::Recording& r = recs_[i];
    RawNodeSample& s = out[i];
    s.status = NodeStatus::kOk;
    s.counter = ++counters_[i];
    s.device_time_ns = r.time_ns[position_] + loop_offset_ns_;
    s.receive_time_ns = now;
    s.gyr = r.gyr[position_];
    s.acc = r.acc[position_];
    s.has_mag = !r.mag[position_].array().isNaN().any();
    s.mag = s.has_mag ? r.mag[position_] : Eigen::Vector3d::Zero();
    // A recording's NaN gyro or accelerometer row is a sample the node lost.
    if (!s.gyr.allFinite() || !s.acc.allFinite()) s.status = NodeStatus::kCorrupt;
  }
  position_ += decimation(base_rate_, rate_.load());
  return true;
}

}  // namespace mimu::hub
