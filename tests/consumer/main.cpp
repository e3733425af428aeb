// Uses the installed library through its public headers only: reads a BROAD
// trial (HDF5), runs EKF#2 and prints the BROAD figures; without a trial,
// runs a filter on a synthetic rest.
#include <cstdio>
#include <filesystem>

#include "mimu/eval/metrics.hpp"
#include "mimu/eval/offline.hpp"
#include "mimu/fusion/registry.hpp"
#include "mimu/io/readers.hpp"

int main(int argc, char** argv) {
  auto filter = mimu::fusion::make_filter<double>("robust");
  mimu::fusion::ImuSample<double> s;
  s.acc = {0, 0, 9.81};
  s.mag = {0, 20, -40};
  s.has_mag = true;
  for (int i = 0; i < 100; ++i) {
    s.t_ns = i * 10'000'000;
    filter->update(s);
  }
  const auto q = filter->quaternion();
  std::printf("robust at rest: q = [%.6f, %.6f, %.6f, %.6f]\n", q[0], q[1], q[2], q[3]);
  if (argc > 1 && std::filesystem::exists(argv[1])) {
    const auto rec = mimu::io::read_recording(argv[1]);
    mimu::eval::RunOptions opt;
    opt.filter = "ekf2";
    const auto est = mimu::eval::run_filter(rec, opt);
    const auto e = mimu::eval::broad_errors(est.quat, rec.ref_quat, rec.movement);
    std::printf("ekf2 on %s: total %.3f deg over %zu samples\n", argv[1], e.total_rmse_deg,
                e.samples);
  }
  return std::abs(q[0]) > 0.5 ? 0 : 1;  // heading north, level: near identity
}
