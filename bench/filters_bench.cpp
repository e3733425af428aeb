// Cost of one filter update, per filter and scalar type (Google Benchmark).
// Run through `mimu bench`, which adds medians, ratios and nodes per core.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "bench_registry.hpp"
#include "mimu/fusion/registry.hpp"
#include "mimu/io/readers.hpp"

namespace mimu::bench {

namespace {

/// A deterministic 286 Hz-like stream: varied rotation, gravity plus body
/// acceleration, earth field with noise, so every branch of the filters runs.
template <typename T>
std::vector<fusion::ImuSample<T>> make_stream(std::size_t n) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<fusion::ImuSample<T>> out(n);
  Eigen::Vector4d q(1, 0, 0, 0);
  const double dt = 1.0 / 1000.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) * dt;
    const Eigen::Vector3d w(2.0 * std::sin(1.1 * t), 1.5 * std::cos(0.7 * t),
                            2.5 * std::sin(0.3 * t));
    q = math::quat_normalized<double>(math::quat_multiply<double>(
        q, math::quat_from_rotation_vector<double>(Eigen::Vector3d(w * dt))));
    auto& s = out[i];
    s.t_ns = static_cast<std::int64_t>(i) * 1'000'000;
    s.gyr = (w + 0.01 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng))).cast<T>();
    const Eigen::Vector3d lin(0.5 * std::sin(5 * t), 0.3 * std::cos(3 * t), 0.0);
    s.acc = math::rotate_inverse<double>(q, Eigen::Vector3d(lin + Eigen::Vector3d(0, 0, 9.81)))
                .cast<T>();
    s.mag = (math::rotate_inverse<double>(q, Eigen::Vector3d(0, 19, -45)) +
             0.3 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng)))
                .cast<T>();
    s.has_mag = true;
  }
  return out;
}

template <typename T>
void bm_filter_update(benchmark::State& state, const char* name) {
  static const auto stream = make_stream<T>(8192);
  auto filter = fusion::make_filter<T>(name);
  std::size_t i = 0;
  for (auto _ : state) {
    filter->update(stream[i]);
    benchmark::DoNotOptimize(filter->quaternion());
    if (++i == stream.size()) i = 0;  // wrap: time steps then jump back, flagged, cheap
  }
  state.SetItemsProcessed(state.iterations());
}

/// Real samples: BROAD trial 01 (286 Hz, 9D, mostly moving), from
/// $MIMU_BROAD_DIR or the build's configured folder; empty when absent.
std::vector<fusion::ImuSample<double>> broad_stream() {
  const char* env = std::getenv("MIMU_BROAD_DIR");
  const std::filesystem::path dir = env ? env : MIMU_BENCH_BROAD_DIR;
  const auto file = dir / "01_undisturbed_slow_rotation_A.hdf5";
  std::vector<fusion::ImuSample<double>> out;
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return out;
  try {
    const io::Recording rec = io::read_recording(file.string());
    out.resize(rec.size());
    for (std::size_t i = 0; i < rec.size(); ++i) {
      out[i].t_ns = rec.time_ns[i];
      out[i].gyr = rec.gyr[i];
      out[i].acc = rec.acc[i];
      out[i].mag = rec.mag[i];
      out[i].has_mag = rec.mag[i].allFinite();
    }
  } catch (const std::exception&) {
    out.clear();  // unreadable: the benchmark reports itself skipped
  }
  return out;
}

/// One update on the real samples, in order; the filter is rebuilt at the
/// end of the recording, so every update is a real one.
void bm_filter_update_broad(benchmark::State& state, const char* name) {
  static const auto stream = broad_stream();
  if (stream.empty()) {
    state.SkipWithError("BROAD trial 01 not found (set MIMU_BROAD_DIR)");
    return;
  }
  auto filter = fusion::make_filter<double>(name);
  std::size_t i = 0;
  for (auto _ : state) {
    filter->update(stream[i]);
    benchmark::DoNotOptimize(filter->quaternion());
    if (++i == stream.size()) {
      state.PauseTiming();
      filter = fusion::make_filter<double>(name);
      i = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}

}  // namespace

void register_filter_benchmarks() {
  static bool done = false;
  if (done) return;
  done = true;
  for (const std::string& filter : fusion::filter_names()) {
    const char* name = filter.c_str();  // filter_names() is static: stays valid
    benchmark::RegisterBenchmark(
        (std::string("update/") + name + "/double").c_str(),
        [name](benchmark::State& s) { bm_filter_update<double>(s, name); });
    benchmark::RegisterBenchmark((std::string("update/") + name + "/float").c_str(),
                                 [name](benchmark::State& s) { bm_filter_update<float>(s, name); });
    benchmark::RegisterBenchmark((std::string("broad/") + name + "/double").c_str(),
                                 [name](benchmark::State& s) { bm_filter_update_broad(s, name); });
  }
}

}  // namespace mimu::bench
