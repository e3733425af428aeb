// mimu bench: ns per filter update (median of repetitions) on a synthetic
// stream and on BROAD's real samples, the ratio to Madgwick measured in the
// same run on the same stream, and how many 1 kHz nodes one core runs.
#include <fmt/format.h>

#include <map>

#include "commands.hpp"

#ifdef MIMU_HAVE_BENCH
#include <benchmark/benchmark.h>

#include "bench_registry.hpp"
#include "sim_bench_registry.hpp"
#endif

namespace mimu::cli {

#ifdef MIMU_HAVE_BENCH
namespace {

/// Keeps the median aggregate of every benchmark, and prints nothing itself.
class MedianCollector : public benchmark::BenchmarkReporter {
 public:
  bool ReportContext(const Context&) override { return true; }
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs)
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median")
        ns[r.run_name.function_name] = r.GetAdjustedRealTime();
  }
  std::map<std::string, double> ns;
};

struct BenchArgs {
  int repetitions = 7;
  double min_time = 0.2;
  std::string filter_regex = ".*";
  bool sim = false;
};

// The simulator's session benchmark: seconds per session, not per update.
void run_sim_bench(const BenchArgs& a) {
  bench::register_sim_benchmarks();
  std::vector<std::string> argv_s = {"mimu-bench",
                                     fmt::format("--benchmark_repetitions={}", a.repetitions),
                                     "--benchmark_filter=sim/"};
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  int argc = static_cast<int>(argv.size());
  benchmark::Initialize(&argc, argv.data());
  // One repetition reports no aggregate: then keep the run itself.
  struct Collector : benchmark::BenchmarkReporter {
    bool ReportContext(const Context&) override { return true; }
    void ReportRuns(const std::vector<Run>& runs) override {
      for (const auto& r : runs)
        if (r.run_type == Run::RT_Iteration || r.aggregate_name == "median")
          s[r.run_name.function_name] = r.GetAdjustedRealTime();
    }
    std::map<std::string, double> s;
  } rep;
  fmt::print(stderr, "running simulator benchmarks ({} repetitions each)...\n", a.repetitions);
  benchmark::RunSpecifiedBenchmarks(&rep);
  for (const auto& [name, t] : rep.s)
    fmt::print("{:<28} {:>10.2f} s per session ({}; one thread, no file written)\n", name, t,
               a.repetitions > 1 ? "median" : "one run");
}

void run_bench(const BenchArgs& a) {
  if (a.sim) return run_sim_bench(a);
  bench::register_filter_benchmarks();
  std::vector<std::string> argv_s = {
      "mimu-bench", fmt::format("--benchmark_repetitions={}", a.repetitions),
      fmt::format("--benchmark_min_time={}", a.min_time), "--benchmark_report_aggregates_only=true",
      "--benchmark_filter=" + a.filter_regex};
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  int argc = static_cast<int>(argv.size());
  benchmark::Initialize(&argc, argv.data());
  MedianCollector rep;
  fmt::print(stderr, "running filter benchmarks ({} repetitions each)...\n", a.repetitions);
  benchmark::RunSpecifiedBenchmarks(&rep);
  // Ratios against Madgwick (double) on the same stream: the synthetic one
  // for update/..., BROAD's real samples for broad/....
  const auto base_for = [&rep](const std::string& name) {
    const std::string key =
        name.rfind("broad/", 0) == 0 ? "broad/madgwick/double" : "update/madgwick/double";
    return rep.ns.count(key) ? rep.ns[key] : 0.0;
  };
  fmt::print("{:<28} {:>12} {:>16} {:>22}\n", "benchmark", "ns/update", "x madgwick(dbl)",
             "1 kHz nodes per core");
  for (const auto& [name, ns] : rep.ns) {
    const double base = base_for(name);
    fmt::print("{:<28} {:>12.1f} {:>16.2f} {:>22.0f}\n", name, ns, base > 0 ? ns / base : 0.0,
               ns > 0 ? 1e9 / (ns * 1000.0) : 0.0);
  }
  fmt::print("(medians of {} repetitions; ratios are against Madgwick in the same run)\n",
             a.repetitions);
}

}  // namespace
#endif

void add_bench_command(CLI::App& app) {
#ifdef MIMU_HAVE_BENCH
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand("bench", "Benchmark the filters (ns per update, medians)");
  cmd->add_option("--repetitions", args->repetitions, "Repetitions per benchmark")
      ->capture_default_str();
  cmd->add_option("--min-time", args->min_time, "Seconds per repetition")->capture_default_str();
  cmd->add_option("--filter", args->filter_regex, "Regex over benchmark names")
      ->capture_default_str();
  cmd->add_flag("--sim", args->sim,
                "Benchmark the simulator instead (7 nodes x 1 kHz x 60 s walking, s per session)");
  cmd->callback([args] { run_bench(*args); });
#else
  (void)app;
#endif
}

}  // namespace mimu::cli
