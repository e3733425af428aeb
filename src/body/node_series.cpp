#include "mimu/body/node_series.hpp"

#include <algorithm>

namespace mimu::body {

NodeSeries fuse_node(const io::Recording& rec, const std::string& name,
                     const eval::RunOptions& opt) {
  const io::Estimates est = eval::run_filter(rec, opt);
  NodeSeries n;
  n.name = name;
  n.rate_hz = rec.sampling_rate_hz;
  n.quat = est.quat;
  n.time_s.reserve(rec.size());
  n.gyr.reserve(rec.size());
  n.acc.reserve(rec.size());
  const std::int64_t t0 = rec.time_ns.empty() ? 0 : rec.time_ns.front();
  for (std::size_t k = 0; k < rec.size(); ++k) {
    const double t = rec.time_ns.size() == rec.size()
                         ? 1e-9 * static_cast<double>(rec.time_ns[k] - t0)
                         : static_cast<double>(k) / rec.sampling_rate_hz;
    n.time_s.push_back(t);
    n.gyr.push_back(opt.calibration ? opt.calibration->gyr.apply<double>(rec.gyr[k]) : rec.gyr[k]);
    n.acc.push_back(opt.calibration ? opt.calibration->acc.apply<double>(rec.acc[k]) : rec.acc[k]);
  }
  return n;
}

eval::RunOptions segment_run_options(const BodyModel& model, std::size_t i, eval::RunOptions opt) {
  if (model.segments.at(i).is_foot() && opt.filter == "robust" &&
      !opt.params.contains("stance_update"))
    opt.params["stance_update"] = true;
  return opt;
}

std::size_t sample_at(const NodeSeries& n, double t_s) {
  return static_cast<std::size_t>(std::lower_bound(n.time_s.begin(), n.time_s.end(), t_s) -
                                  n.time_s.begin());
}

}  // namespace mimu::body
