#include "mimu/hub/acquisition/pipeline.hpp"

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "mimu/fusion/registry.hpp"

namespace mimu::hub {

namespace {
// A node silent for longer than this comes back with a fresh filter: its
// held orientation is stale and integrating across the gap means nothing.
constexpr std::int64_t kRestartGapNs = 250'000'000;
constexpr std::size_t kMaxStageFailures = 32;
}  // namespace

const std::vector<double>& rate_presets() {
  static const std::vector<double> r = {100.0, 200.0, 500.0, 1000.0};
  return r;
}

bool is_rate_preset(double hz) {
  const auto& r = rate_presets();
  return std::find(r.begin(), r.end(), hz) != r.end();
}

bool make_thread_realtime(int priority) {
  if (priority <= 0) return true;
  sched_param sp{};
  sp.sched_priority = std::min(priority, 99);
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0;
}

std::int64_t hub_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

Pipeline::Pipeline(std::unique_ptr<NodeSource> source,
                   std::vector<sensor::NodeCalibration> calibrations, PipelineOptions opt)
    : source_(std::move(source)), opt_(std::move(opt)) {
  if (!source_) throw std::invalid_argument("pipeline: no node source");
  if (!(opt_.speed >= 0.0)) throw std::invalid_argument("pipeline: speed must be >= 0");
  nodes_ = source_->nodes();
  calibrations_ = std::move(calibrations);
  calibrations_.resize(nodes_.size());
  pending_cal_.resize(nodes_.size());
  clocks_.resize(nodes_.size());
  make_filters(opt_.filter, opt_.filter_params);
  running_ = opt_.start_running;
  status_.running = opt_.start_running;
  status_.rate_hz = source_->rate();
  status_.filter = opt_.filter;
  status_.nodes.resize(nodes_.size());
  counters_.resize(nodes_.size());
  auto first = std::make_shared<Frame>();
  first->nodes.resize(nodes_.size());
  last_frame_ = first;
}

Pipeline::~Pipeline() {
  shutdown();
}

void Pipeline::make_filters(const std::string& name, const nlohmann::json& params) {
  eval::NodeFrontEndOptions o;
  o.filter = name;
  o.params = params;
  std::vector<eval::NodeFrontEnd<double>> f;
  f.reserve(nodes_.size());
  for (std::size_t i = 0; i < nodes_.size(); ++i) f.emplace_back(o, calibrations_[i]);
  fusion_ = std::move(f);
}

void Pipeline::launch() {
  if (thread_.joinable()) return;
  thread_ = std::thread([this] { run(); });
}

void Pipeline::shutdown() {
  stop_ = true;
  { std::lock_guard lock(run_mutex_); }
  run_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Pipeline::set_running(bool run) {
  {
    std::lock_guard lock(run_mutex_);
    running_ = run;
  }
  run_cv_.notify_all();
  std::lock_guard lock(status_mutex_);
  status_.running = run;
}

void Pipeline::set_rate(double hz) {
  if (!is_rate_preset(hz) || !source_->supports_rate(hz))
    throw std::invalid_argument("rate " + std::to_string(hz) +
                                " Hz: not a preset (100, 200, 500, 1000) this source supports");
  std::lock_guard lock(pending_mutex_);
  pending_rate_ = hz;
  has_pending_ = true;
}

void Pipeline::set_filter(const std::string& name, const nlohmann::json& params) {
  (void)fusion::make_filter<double>(name, params);  // throws ParamError naming the field
  std::lock_guard lock(pending_mutex_);
  pending_filter_ = std::make_pair(name, params);
  has_pending_ = true;
}

void Pipeline::set_calibration(std::size_t node, const sensor::NodeCalibration& cal) {
  if (node >= nodes_.size())
    throw std::out_of_range("node " + std::to_string(node) + " does not exist (" +
                            std::to_string(nodes_.size()) + " nodes)");
  std::lock_guard lock(pending_mutex_);
  pending_cal_[node] = cal;
  has_pending_ = true;
}

sensor::NodeCalibration Pipeline::calibration(std::size_t node) const {
  if (node >= nodes_.size())
    throw std::out_of_range("node " + std::to_string(node) + " does not exist (" +
                            std::to_string(nodes_.size()) + " nodes)");
  std::lock_guard lock(pending_mutex_);
  if (pending_cal_[node]) return *pending_cal_[node];
  return calibrations_[node];  // written only by the pipeline thread under pending_mutex_
}

void Pipeline::add_consumer(std::shared_ptr<FrameConsumer> c) {
  std::lock_guard lock(consumers_mutex_);
  consumers_.push_back(std::move(c));
}

void Pipeline::remove_consumer(const FrameConsumer* c) {
  std::lock_guard lock(consumers_mutex_);
  std::erase_if(consumers_, [c](const auto& p) { return p.get() == c; });
}

void Pipeline::set_stage(std::shared_ptr<FrameStage> stage) {
  std::lock_guard lock(consumers_mutex_);
  stage_ = std::move(stage);
}

PipelineStatus Pipeline::status() const {
  std::lock_guard lock(status_mutex_);
  PipelineStatus s = status_;
  s.mean_tick_work_us = s.ticks ? work_ns_sum_ / static_cast<double>(s.ticks) * 1e-3 : 0.0;
  return s;
}

bool Pipeline::wait_for_ticks(std::uint64_t ticks, std::chrono::milliseconds timeout) const {
  std::unique_lock lock(status_mutex_);
  return status_cv_.wait_for(lock, timeout, [&] {
    return status_.ticks >= ticks || status_.ended;
  }) && status_.ticks >= ticks;
}

void Pipeline::apply_pending() {
  std::lock_guard lock(pending_mutex_);
  if (pending_rate_) {
    source_->set_rate(*pending_rate_);
    pending_rate_.reset();
  }
  if (pending_filter_) {
    make_filters(pending_filter_->first, pending_filter_->second);
    {
      std::lock_guard slock(status_mutex_);
      status_.filter = pending_filter_->first;
    }
    pending_filter_.reset();
  }
  for (std::size_t i = 0; i < pending_cal_.size(); ++i)
    if (pending_cal_[i]) {
      calibrations_[i] = *pending_cal_[i];
      fusion_[i].set_calibration(calibrations_[i]);
      pending_cal_[i].reset();
    }
  has_pending_ = false;
}

void Pipeline::process_tick(Frame& frame, const std::vector<RawNodeSample>& raw) {
  const std::size_t n = nodes_.size();
  frame.nodes.resize(n);
  // The filters run without the status lock (status() must never wait on a
  // tick's fusion); the counters are published under it once per tick.
  for (std::size_t i = 0; i < n; ++i) {
    NodeFrame& nf = frame.nodes[i];
    const RawNodeSample& r = i < raw.size() ? raw[i] : RawNodeSample{};
    NodeCounters& cnt = counters_[i];
    const bool usable = r.status == NodeStatus::kOk || r.status == NodeStatus::kLate;
    switch (r.status) {
      case NodeStatus::kOk:
        ++cnt.ok;
        break;
      case NodeStatus::kMissing:
        ++cnt.missing;
        break;
      case NodeStatus::kLate:
        ++cnt.late;
        break;
      case NodeStatus::kCorrupt:
        ++cnt.corrupt;
        break;
    }
    if (r.status == NodeStatus::kMissing && cnt.present) ++cnt.dropouts;
    if (usable && !cnt.present && cnt.dropouts > cnt.returns) ++cnt.returns;
    cnt.present = r.status != NodeStatus::kMissing;
    if (!usable) {
      nf = last_frame_->nodes[i];  // hold the last known values
      nf.raw = r;
      nf.fresh = false;
      nf.filter_flags = 0;
      continue;
    }
    // Each node's clock offset and drift against the hub's receive clock.
    ClockModel& clock = clocks_[i];
    clock.add(r.device_time_ns, r.receive_time_ns);
    cnt.clock_offset_ns = clock.offset_ns();
    cnt.clock_drift_ppm = clock.drift_ppm();
    cnt.clock_residual_ns = clock.residual_rms_ns();
    eval::NodeFrontEnd<double>& fu = fusion_[i];
    // A node that comes back after a long silence restarts its filter.
    if (fu.started() && r.device_time_ns - fu.last_time_ns() > kRestartGapNs) fu.filter().reset();
    const eval::FrontEndSample c = fu.update(r.device_time_ns, r.gyr, r.acc, r.mag, r.has_mag);
    nf.raw = r;
    nf.gyr = c.gyr;
    nf.acc = c.acc;
    nf.mag = r.has_mag ? c.mag : last_frame_->nodes[i].mag;
    nf.quat = fu.filter().quaternion();
    nf.filter_flags = fu.filter().flags();
    nf.fresh = true;
  }
  std::lock_guard slock(status_mutex_);
  status_.nodes = counters_;
}

void Pipeline::run() {
  using clock = std::chrono::steady_clock;
  if (!make_thread_realtime(opt_.realtime_priority)) {
    std::lock_guard lock(status_mutex_);
    status_.stage_failures.push_back("realtime priority refused by the system; running as normal");
  }
  std::vector<RawNodeSample> raw;
  std::uint64_t tick = 0;
  auto deadline = clock::now();
  std::vector<ChannelValue> derived_scratch;
  std::vector<std::string> failures;
  std::vector<std::shared_ptr<FrameConsumer>> consumers;
  while (!stop_) {
    // Whatever a tick throws (a source, a filter, a consumer, no memory) is
    // reported in the status and the next tick runs: the thread must not end
    // the process, which would lose every client's and the recording's data.
    try {
      if (!running_) {
        std::unique_lock lock(run_mutex_);
        run_cv_.wait(lock, [&] { return running_.load() || stop_.load(); });
        deadline = clock::now();
        continue;
      }
      if (has_pending_) apply_pending();
      const double rate = source_->rate();
      const auto now_tp = clock::now();
      const double lag_ns = static_cast<double>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(now_tp - deadline).count());

      auto frame = std::make_shared<Frame>();
      frame->tick = tick;
      frame->time_ns = hub_now_ns();
      frame->rate_hz = rate;
      if (!source_->read_tick(tick, raw)) {
        std::lock_guard lock(status_mutex_);
        status_.ended = true;
        status_.running = false;
        status_cv_.notify_all();
        break;
      }
      process_tick(*frame, raw);

      std::shared_ptr<FrameStage> stage;
      {
        std::lock_guard lock(consumers_mutex_);
        stage = stage_;
        consumers = consumers_;
      }
      auto derived = std::make_shared<std::vector<ChannelValue>>();
      if (stage) {
        failures.clear();
        stage->process(*frame, *derived, failures);
        if (!failures.empty()) {
          std::lock_guard lock(status_mutex_);
          for (auto& f : failures) status_.stage_failures.push_back(f);
          while (status_.stage_failures.size() > kMaxStageFailures)
            status_.stage_failures.erase(status_.stage_failures.begin());
        }
      }
      last_frame_ = frame;
      const FrameEvent ev{frame, derived};
      for (const auto& c : consumers) {
        try {
          c->offer(ev);
        } catch (const std::exception& e) {
          std::lock_guard lock(status_mutex_);
          status_.stage_failures.push_back(std::string("a frame consumer threw: ") + e.what());
          while (status_.stage_failures.size() > kMaxStageFailures)
            status_.stage_failures.erase(status_.stage_failures.begin());
        }
      }
      consumers.clear();

      const double period_ns = 1e9 / rate;
      const double work_ns = static_cast<double>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(clock::now() - now_tp).count());
      {
        std::lock_guard lock(status_mutex_);
        status_.ticks = ++tick;
        status_.rate_hz = rate;
        work_ns_sum_ += work_ns;
        if (lag_ns > period_ns) ++status_.late_ticks;
        status_.max_lag_ms = std::max(status_.max_lag_ms, lag_ns * 1e-6);
      }
      status_cv_.notify_all();

      if (opt_.speed > 0) {
        deadline += std::chrono::nanoseconds(static_cast<std::int64_t>(period_ns / opt_.speed));
        // More than a second behind (the machine stalled): catch up from now
        // rather than run a second of ticks back to back.
        if (clock::now() - deadline > std::chrono::seconds(1)) deadline = clock::now();
        std::this_thread::sleep_until(deadline);
      }
    } catch (const std::exception& e) {
      consumers.clear();
      {
        std::lock_guard lock(status_mutex_);
        status_.stage_failures.push_back(std::string("pipeline tick failed: ") + e.what());
        while (status_.stage_failures.size() > kMaxStageFailures)
          status_.stage_failures.erase(status_.stage_failures.begin());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      deadline = clock::now();
    }
  }
}

}  // namespace mimu::hub
