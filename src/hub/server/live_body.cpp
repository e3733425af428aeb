#include "mimu/hub/server/live_body.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "mimu/body/joint_angles.hpp"
#include "mimu/body/reset.hpp"
#include "mimu/math/quaternion.hpp"

namespace mimu::hub {

namespace {

using nlohmann::json;

// The nominal strapping as a calibration: the segment frame's axes (x
// anterior, y superior, z = x × y, right) written in the sensor frame are the
// columns of the segment-to-sensor rotation.
std::shared_ptr<const body::BodyCalibration> nominal_calibration(const body::BodyModel& m) {
  auto cal = std::make_shared<body::BodyCalibration>();
  cal->model = m.name;
  cal->method = "nominal";
  for (const auto& s : m.segments) {
    if (!s.has_node_axes) return nullptr;
    Eigen::Matrix3d r;
    r.col(0) = s.node_anterior;
    r.col(1) = s.node_superior;
    r.col(2) = s.node_anterior.cross(s.node_superior);
    body::SegmentCalibration sc;
    sc.segment = s.name;
    sc.node = s.node;
    sc.q_segment_in_sensor = math::quat_from_rotation_matrix<double>(r);
    sc.frame_source = "nominal";
    cal->segments.push_back(sc);
  }
  return cal;
}

json vec(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

}  // namespace

LiveBody::LiveBody(body::BodyModel model, const std::vector<NodeInfo>& nodes, LiveBodyOptions opt)
    : model_(std::move(model)), opt_(std::move(opt)) {
  for (const auto& s : model_.segments) {
    std::size_t k = 0;
    while (k < nodes.size() && nodes[k].name != s.node) ++k;
    if (k == nodes.size())
      throw body::BodyError(model_.source + ": segment '" + s.name + "': node '" + s.node +
                            "' is not among the hub's nodes");
    node_of_segment_.push_back(k);
  }
  joints_ = model_.joints();
  cal_ = nominal_calibration(model_);
  cal_source_ = cal_ ? "nominal" : "none";
  tilt_on_ = body::stance_tilt_applies(opt_.stance_tilt, opt_.filter);
  tilt_q_.resize(model_.segments.size());
  tilt_gyr_.resize(model_.segments.size());
  tilt_acc_.resize(model_.segments.size());
}

LiveBody::~LiveBody() {
  stopping_ = true;
  if (worker_.joinable()) worker_.join();
}

void LiveBody::offer(const FrameEvent& ev) {
  const Frame& f = *ev.frame;
  if (f.nodes.size() <= *std::max_element(node_of_segment_.begin(), node_of_segment_.end()))
    return;  // not this chain's frame
  std::string cue;
  const double dt = 1.0 / std::max(f.rate_hz, 1.0);
  {
    std::lock_guard lock(mu_);
    last_ = ev.frame;
    if (tilt_ && tilt_on_) {
      // Every frame, as offline every sample: the held lean is low-passed
      // over the stances and followed through the root's heading.
      for (std::size_t i = 0; i < tilt_q_.size(); ++i) {
        const NodeFrame& n = f.nodes[node_of_segment_[i]];
        tilt_q_[i] = cal_->segment_orientation(i, n.quat);
        tilt_gyr_[i] = n.gyr;
        tilt_acc_[i] = n.acc;
      }
      tilt_->update(tilt_started_ ? dt : 0.0, tilt_q_, tilt_gyr_, tilt_acc_);
      tilt_started_ = true;
    }
    if (phase_ != Phase::kStill && phase_ != Phase::kMoving) return;
    if (awaiting_cue_) return;
    phase_t_s_ = phase_t_s_ < 0 ? 0.0 : phase_t_s_ + dt;
    const double t = phase_t_s_;
    for (std::size_t i = 0; i < series_.size(); ++i) {
      const NodeFrame& n = f.nodes[node_of_segment_[i]];
      body::NodeSeries& s = series_[i];
      s.rate_hz = f.rate_hz;
      s.time_s.push_back(t);
      s.quat.push_back(n.quat);
      s.gyr.push_back(n.gyr);
      s.acc.push_back(n.acc);
    }
    if (phase_ == Phase::kStill && t >= static_s_) {
      phase_ = Phase::kMoving;
      cue = "move";
    } else if (phase_ == Phase::kMoving && t >= static_s_ + functional_s_) {
      phase_ = Phase::kSolving;
      if (worker_.joinable()) worker_.join();  // the last one has finished: phase was idle
      worker_ = std::thread([this, s = std::move(series_), a = static_s_,
                             b = functional_s_]() mutable { solve(std::move(s), a, b); });
      series_.clear();
    }
  }
  if (!cue.empty() && cue_) cue_(cue);
}

json LiveBody::start_calibration(double static_s, double functional_s) {
  for (const double d : {static_s, functional_s})
    if (!(d >= 1.0 && d <= opt_.max_phase_s))
      throw std::invalid_argument("calibration phases last from 1 to " +
                                  std::to_string(static_cast<int>(opt_.max_phase_s)) + " s");
  {
    std::lock_guard lock(mu_);
    if (phase_ != Phase::kIdle) throw std::runtime_error("a body calibration is running already");
    phase_ = Phase::kStill;
    static_s_ = static_s;
    functional_s_ = functional_s;
    phase_t_s_ = -1.0;
    awaiting_cue_ = true;
    error_.clear();
    warnings_.clear();
    series_.assign(model_.segments.size(), {});
    for (std::size_t i = 0; i < series_.size(); ++i) series_[i].name = model_.segments[i].node;
  }
  if (cue_) cue_("stand");
  {
    std::lock_guard lock(mu_);
    awaiting_cue_ = false;
  }
  return {{"phase", "still"}, {"static_s", static_s}, {"functional_s", functional_s}};
}

void LiveBody::solve(std::vector<body::NodeSeries> series, double static_s, double functional_s) {
  std::shared_ptr<body::BodyCalibration> cal;
  std::optional<body::StanceTilt> tilt;
  std::string error;
  try {
    std::vector<const body::NodeSeries*> nodes;
    for (const auto& s : series) nodes.push_back(&s);
    const double settle = std::min(opt_.settle_s, 0.5 * static_s);
    cal = std::make_shared<body::BodyCalibration>(
        body::calibrate_static(model_, nodes, {settle, static_s}, opt_.calibration));
    body::calibrate_functional(model_, nodes, {static_s, static_s + functional_s}, *cal,
                               opt_.calibration);
    body::require_complete(*cal);
    // Each foot's reading of gravity over the same static window as offline.
    tilt.emplace(model_, *cal, body::stance_still_gravity(model_, *cal, nodes),
                 opt_.stance_tilt_options);
  } catch (const std::exception& e) {
    error = e.what();
    cal.reset();
  }
  std::lock_guard lock(mu_);
  if (cal) {
    warnings_ = cal->warnings;
    cal_ = std::move(cal);
    cal_source_ = "calibrated";
    ++calibrations_;
    tilt_new_ = tilt;
    tilt_ = std::move(tilt);
    tilt_started_ = false;
  }
  error_ = error;
  phase_ = Phase::kIdle;
}

json LiveBody::reset_heading(std::optional<double> target_rad) {
  std::lock_guard lock(mu_);
  if (!last_) throw std::runtime_error("heading reset: no frame yet");
  if (!cal_) throw std::runtime_error("heading reset: the body has no calibration yet");
  std::vector<body::Quatd> q;
  for (const std::size_t k : node_of_segment_) q.push_back(last_->nodes[k].quat);
  auto cal = std::make_shared<body::BodyCalibration>(*cal_);
  body::reset_body_heading(*cal, q, target_rad);
  const double heading = body::segment_heading(cal->segment_orientation(0, q[0]));
  cal_ = std::move(cal);
  return {{"tick", last_->tick}, {"heading_deg", heading * 180.0 / M_PI}};
}

void LiveBody::set_filter(const std::string& filter) {
  std::lock_guard lock(mu_);
  tilt_on_ = body::stance_tilt_applies(opt_.stance_tilt, filter);
  // The new filters start from their own first samples: what was held
  // belongs to the old ones.
  tilt_ = tilt_new_;
  tilt_started_ = false;
}

json LiveBody::pose(const Frame& f) const {
  std::shared_ptr<const body::BodyCalibration> cal;
  std::vector<body::Quatd> turn;  // per segment; empty: none
  {
    std::lock_guard lock(mu_);
    cal = cal_;
    if (tilt_ && tilt_on_ && tilt_started_)
      for (std::size_t i = 0; i < model_.segments.size(); ++i) turn.push_back(tilt_->turn(i));
  }
  if (!cal || f.nodes.size() <= *std::max_element(node_of_segment_.begin(), node_of_segment_.end()))
    return nullptr;
  const std::size_t n = model_.segments.size();
  std::vector<body::Quatd> q(n);
  std::vector<Eigen::Vector3d> p(n);
  for (std::size_t i = 0; i < n; ++i) {
    q[i] = cal->segment_orientation(i, f.nodes[node_of_segment_[i]].quat);
    if (!turn.empty()) q[i] = math::quat_multiply<double>(turn[i], q[i]);
    const auto& s = model_.segments[i];
    // The root stands at its rest height above the ENU origin; every joint
    // sits at its offset in the parent segment's frame.
    p[i] = s.parent < 0 ? Eigen::Vector3d(0, 0, s.offset_m.y())
                        : Eigen::Vector3d(p[static_cast<std::size_t>(s.parent)] +
                                          math::rotate<double>(
                                              q[static_cast<std::size_t>(s.parent)], s.offset_m));
  }
  json angles = json::array(), segments = json::array();
  for (const int j : joints_) {
    const auto& s = model_.segments[static_cast<std::size_t>(j)];
    const auto a = body::joint_angles(s.joint_type, s.side, q[static_cast<std::size_t>(s.parent)],
                                      q[static_cast<std::size_t>(j)]);
    angles.push_back({a.deg[0], a.deg[1], a.deg[2]});
  }
  for (std::size_t i = 0; i < n; ++i) {
    json ends = json::array();
    for (std::size_t c = 0; c < n; ++c)
      if (model_.segments[c].parent == static_cast<int>(i)) ends.push_back(vec(p[c]));
    if (ends.empty()) {
      // A leaf ends at end_m, or a short stub along its long axis.
      const Eigen::Vector3d e = model_.segments[i].end_m.value_or(Eigen::Vector3d(0, -0.2, 0));
      ends.push_back(vec(p[i] + math::rotate<double>(q[i], e)));
    }
    segments.push_back(
        {{"q", {q[i][0], q[i][1], q[i][2], q[i][3]}}, {"p", vec(p[i])}, {"ends", ends}});
  }
  return {{"tick", f.tick}, {"angles", angles}, {"segments", segments}};
}

json LiveBody::latest() const {
  std::shared_ptr<const Frame> f;
  {
    std::lock_guard lock(mu_);
    f = last_;
  }
  return f ? pose(*f) : json(nullptr);
}

json LiveBody::calibration_json() const {
  std::lock_guard lock(mu_);
  return cal_ ? body::to_json(*cal_) : json(nullptr);
}

json LiveBody::status() const {
  json segs = json::array(), joints = json::array();
  for (const auto& s : model_.segments)
    segs.push_back(
        {{"name", s.name},
         {"node", s.node},
         {"parent", s.parent < 0
                        ? json(nullptr)
                        : json(model_.segments[static_cast<std::size_t>(s.parent)].name)}});
  for (const int j : joints_) {
    const auto& s = model_.segments[static_cast<std::size_t>(j)];
    const auto& ch = body::joint_channel_names(s.joint_type);
    joints.push_back({{"name", s.joint},
                      {"type", body::joint_type_name(s.joint_type)},
                      {"side", body::side_name(s.side)},
                      {"channels", {ch[0], ch[1], ch[2]}}});
  }
  std::lock_guard lock(mu_);
  static const char* const names[] = {"idle", "still", "moving", "solving"};
  double progress = 0;
  if (phase_ == Phase::kStill || phase_ == Phase::kMoving) {
    const double t = series_.empty() || series_[0].time_s.empty() ? 0 : series_[0].time_s.back();
    progress = std::min(1.0, t / (static_s_ + functional_s_));
  } else if (phase_ == Phase::kSolving) {
    progress = 1;
  }
  return {{"model", model_.name},
          {"segments", segs},
          {"joints", joints},
          {"calibration",
           {{"phase", names[static_cast<int>(phase_)]},
            {"progress", progress},
            {"source", cal_source_},
            {"method", cal_ ? json(cal_->method) : json(nullptr)},
            {"calibrations", calibrations_},
            {"error", error_},
            {"warnings", warnings_}}}};
}

}  // namespace mimu::hub
