// The joint-angle plugin: for every frame, each segment's orientation from
// its node's fused orientation and the sensor-to-segment calibration, then
// every joint's three ISB angles, published as "<joint>.<angle>" channels
// ("knee_r.flexion", degrees) on the distal segment's node.
//
// Config (a JSON object):
//   "model":        path to a body model JSON, or the model object itself
//   "calibration":  path to a body calibration JSON, or the object
//   "nodes":        optional: the model node sitting at each chain position
//                   (default: the model's segments' nodes in model order)
//   "heading_reset": optional: "none" (default) or "first_frame" (a
//                   whole-body heading reset on the first complete frame:
//                   start the plugin while the subject stands in the N-pose)
#include <fmt/format.h>

#include <cstring>
#include <exception>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "mimu/body/calibration.hpp"
#include "mimu/body/joint_angles.hpp"
#include "mimu/body/reset.hpp"
#include "mimu/hub/plugins/plugin_abi.h"

namespace {

using mimu::body::Quatd;
using nlohmann::json;

void write_error(char* err, std::size_t size, const std::string& msg) {
  if (err == nullptr || size == 0) return;
  const std::size_t n = std::min(size - 1, msg.size());
  std::memcpy(err, msg.data(), n);
  err[n] = '\0';
}

json load(const json& v, const char* field) {
  if (v.is_object()) return v;
  if (!v.is_string())
    throw std::runtime_error(
        fmt::format("joint_angles config: field '{}': expected a file path "
                    "or an object",
                    field));
  std::ifstream in(v.get<std::string>());
  if (!in)
    throw std::runtime_error(fmt::format("joint_angles config: field '{}': cannot open {}", field,
                                         v.get<std::string>()));
  try {
    return json::parse(in);
  } catch (const json::parse_error& e) {
    throw std::runtime_error(
        fmt::format("{}: not valid JSON ({})", v.get<std::string>(), e.what()));
  }
}

struct Channel {
  std::string name;
  int joint_segment;  // distal segment index
  int angle;          // 0..2
};

struct Instance {
  mimu::body::BodyModel model;
  mimu::body::BodyCalibration cal;
  std::vector<std::size_t> node_of_segment;  // chain index per segment
  std::vector<Channel> channels;
  bool reset_pending = false;
  std::vector<Quatd> seg;  // scratch: segment orientations of this frame
  std::vector<char> ok;
};

Instance* create_instance(const char* config_json, std::size_t node_count) {
  const json cfg = json::parse(config_json != nullptr ? config_json : "{}");
  if (!cfg.is_object()) throw std::runtime_error("joint_angles config: expected a JSON object");
  for (const auto& [k, v] : cfg.items())
    if (k != "model" && k != "calibration" && k != "nodes" && k != "heading_reset")
      throw std::runtime_error(
          fmt::format("joint_angles config: field '{}': unknown (known: model, calibration, nodes, "
                      "heading_reset)",
                      k));
  for (const char* k : {"model", "calibration"})
    if (!cfg.contains(k))
      throw std::runtime_error(fmt::format("joint_angles config: field '{}': missing", k));
  auto inst = std::make_unique<Instance>();
  const std::string model_src =
      cfg.at("model").is_string() ? cfg.at("model").get<std::string>() : "config.model";
  inst->model = mimu::body::parse_body_model(load(cfg.at("model"), "model"), model_src);
  const std::string cal_src = cfg.at("calibration").is_string()
                                  ? cfg.at("calibration").get<std::string>()
                                  : "config.calibration";
  inst->cal = mimu::body::calibration_from_json(load(cfg.at("calibration"), "calibration"), cal_src,
                                                &inst->model);
  std::vector<std::string> chain;
  if (cfg.contains("nodes")) {
    if (!cfg.at("nodes").is_array())
      throw std::runtime_error("joint_angles config: field 'nodes': expected an array of names");
    for (const auto& n : cfg.at("nodes")) {
      if (!n.is_string())
        throw std::runtime_error("joint_angles config: field 'nodes': expected node names");
      chain.push_back(n.get<std::string>());
    }
  } else {
    for (const auto& s : inst->model.segments) chain.push_back(s.node);
  }
  for (const auto& s : inst->model.segments) {
    std::size_t at = chain.size();
    for (std::size_t i = 0; i < chain.size(); ++i)
      if (chain[i] == s.node) at = i;
    if (at == chain.size())
      throw std::runtime_error(
          fmt::format("joint_angles config: field 'nodes': node '{}' of segment '{}' is not listed",
                      s.node, s.name));
    if (at >= node_count)
      throw std::runtime_error(
          fmt::format("joint_angles: node '{}' is chain position {}, but "
                      "the chain has {} node(s)",
                      s.node, at, node_count));
    inst->node_of_segment.push_back(at);
  }
  if (cfg.contains("heading_reset")) {
    const json& h = cfg.at("heading_reset");
    if (h == "first_frame") {
      inst->reset_pending = true;
    } else if (h != "none") {
      throw std::runtime_error(
          "joint_angles config: field 'heading_reset': expected \"none\" or \"first_frame\"");
    }
  }
  for (int c : inst->model.joints()) {
    const auto& s = inst->model.segments[static_cast<std::size_t>(c)];
    const auto& names = mimu::body::joint_channel_names(s.joint_type);
    for (int a = 0; a < 3; ++a)
      inst->channels.push_back({s.joint + "." + names[static_cast<std::size_t>(a)], c, a});
  }
  inst->seg.resize(inst->model.segments.size());
  inst->ok.resize(inst->model.segments.size());
  return inst.release();
}

void* plugin_create(const char* config_json, size_t node_count, double /*rate_hz*/, char* err,
                    size_t err_size) {
  try {
    return create_instance(config_json, node_count);
  } catch (const std::exception& e) {
    write_error(err, err_size, e.what());
  } catch (...) {
    write_error(err, err_size, "joint_angles: unknown error");
  }
  return nullptr;
}

int plugin_on_frame(void* instance, const mimu_plugin_frame* frame, mimu_plugin_emit_fn emit,
                    void* emit_ctx, char* err, size_t err_size) {
  auto* inst = static_cast<Instance*>(instance);
  try {
    const std::size_t n = inst->model.segments.size();
    bool all = true;
    std::vector<Quatd> sensors(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t node = inst->node_of_segment[i];
      inst->ok[i] = node < frame->node_count && frame->nodes[node].status == 0;
      all = all && inst->ok[i];
      if (!inst->ok[i]) continue;
      const double* q = frame->nodes[node].quat;
      sensors[i] = Quatd(q[0], q[1], q[2], q[3]);
    }
    if (inst->reset_pending && all) {
      mimu::body::reset_body_heading(inst->cal, sensors);
      inst->reset_pending = false;
    }
    for (std::size_t i = 0; i < n; ++i)
      if (inst->ok[i]) inst->seg[i] = inst->cal.segment_orientation(i, sensors[i]);
    int last = -1;
    mimu::body::JointAngles a;
    for (const Channel& c : inst->channels) {
      const auto& s = inst->model.segments[static_cast<std::size_t>(c.joint_segment)];
      const auto ci = static_cast<std::size_t>(c.joint_segment);
      const auto pi = static_cast<std::size_t>(s.parent);
      if (!inst->ok[ci] || !inst->ok[pi]) continue;  // no value while a node is missing
      if (c.joint_segment != last) {
        a = mimu::body::joint_angles(s.joint_type, s.side, inst->seg[pi], inst->seg[ci]);
        last = c.joint_segment;
      }
      const mimu_plugin_channel ch{c.name.c_str(), static_cast<int32_t>(inst->node_of_segment[ci]),
                                   a.deg[static_cast<std::size_t>(c.angle)]};
      emit(emit_ctx, &ch);
    }
    return 0;
  } catch (const std::exception& e) {
    write_error(err, err_size, e.what());
  }
  return 1;
}

void plugin_destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {
    MIMU_PLUGIN_ABI_VERSION,
    "joint_angles",
    "1.0.0",
    "ISB joint angles (hip, knee, ankle; shoulder, elbow, wrist, neck) from a body model and "
    "its sensor-to-segment calibration",
    plugin_create,
    plugin_on_frame,
    plugin_destroy,
};

}  // namespace

extern "C" __attribute__((visibility("default"))) const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
