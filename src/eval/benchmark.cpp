#include "mimu/eval/benchmark.hpp"

#include "mimu/io/file_format.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

namespace mimu::eval {

namespace fs = std::filesystem;

std::vector<std::string> expand_inputs(const std::vector<std::string>& inputs) {
  std::vector<std::string> out;
  for (const auto& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::vector<std::string> found;
      for (const auto& e : fs::directory_iterator(in)) {
        if (e.is_regular_file() && io::file_format(e.path().string()) != io::FileFormat::kUnknown)
          found.push_back(e.path().string());
      }
      if (found.empty())
        throw io::IoError(fmt::format("{}: folder holds no .hdf5, .h5 or .csv recording", in));
      std::sort(found.begin(), found.end());
      out.insert(out.end(), found.begin(), found.end());
    } else if (fs::exists(in, ec)) {
      out.push_back(in);
    } else {
      throw io::IoError(fmt::format("{}: no such file or folder", in));
    }
  }
  return out;
}

std::string trial_name(const std::string& path) {
  return fs::path(path).stem().string();
}

std::vector<TrialResult> evaluate_trials(
    const std::vector<io::Recording>& recs, const RunOptions& opt, int threads,
    const std::function<void(std::size_t, std::size_t)>& progress) {
  std::vector<TrialResult> results(recs.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex progress_mutex;
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= recs.size()) return;
      try {
        const io::Estimates est = run_filter(recs[i], opt);
        results[i].name = trial_name(recs[i].source);
        results[i].errors = broad_errors(est.quat, recs[i].ref_quat, recs[i].movement);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
      const std::size_t d = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress(d, recs.size());
      }
    }
  };
  const int n = std::max(1, std::min<int>(threads, static_cast<int>(recs.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < n; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  return results;
}

BroadErrors mean_errors(const std::vector<TrialResult>& results) {
  BroadErrors m;
  if (results.empty()) return m;
  for (const auto& r : results) {
    m.total_rmse_deg += r.errors.total_rmse_deg;
    m.heading_rmse_deg += r.errors.heading_rmse_deg;
    m.inclination_rmse_deg += r.errors.inclination_rmse_deg;
    m.samples += r.errors.samples;
  }
  const double n = static_cast<double>(results.size());
  m.total_rmse_deg /= n;
  m.heading_rmse_deg /= n;
  m.inclination_rmse_deg /= n;
  return m;
}

std::map<std::string, std::vector<std::string>> read_trial_groups(const std::string& path) {
  std::map<std::string, std::vector<std::string>> groups;
  std::ifstream in(path);
  if (!in) return groups;
  try {
    const auto j = nlohmann::json::parse(in);
    for (const auto& [name, t] : j.at("trials").items())
      groups[name] = t.at("groups").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw io::IoError(fmt::format("{}: malformed trials file ({})", path, e.what()));
  }
  return groups;
}

const std::vector<std::string>& broad_tuning_trials() {
  static const std::vector<std::string> t = {
      "01_undisturbed_slow_rotation_A",    "06_undisturbed_fast_rotation_A",
      "10_undisturbed_slow_translation_A", "15_undisturbed_fast_translation_A",
      "21_undisturbed_fast_combined",      "24_disturbed_tapping_A",
      "28_disturbed_stationary_magnet_A",  "32_disturbed_attached_magnet_1cm",
      "36_disturbed_attached_magnet_5cm"};
  return t;
}

const std::vector<std::string>& broad_holdout_trials() {
  static const std::vector<std::string> t = {"03_undisturbed_slow_rotation_C",
                                             "05_undisturbed_slow_rotation_with_breaks_B",
                                             "09_undisturbed_fast_rotation_with_breaks_B",
                                             "12_undisturbed_slow_translation_C",
                                             "18_undisturbed_fast_translation_with_breaks_B",
                                             "26_disturbed_phone_vibration_A",
                                             "30_disturbed_stationary_magnet_C",
                                             "34_disturbed_attached_magnet_3cm"};
  return t;
}

}  // namespace mimu::eval
