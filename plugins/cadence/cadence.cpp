// The step/cadence plugin: for each watched node (a shank or foot), on every
// detected stride, publishes
//   cadence.steps          steps counted so far
//   cadence.steps_per_min  cadence from the last strides
// Config (all optional): node (index to watch; -1, the default, watches all),
// lowpass_hz, threshold_rad_s, min_interval_s, steps_per_peak.
#include <exception>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../common/flat_config.hpp"
#include "mimu/hub/plugins/plugin_abi.h"
#include "step_detector.hpp"

namespace {

using mimu_plugin::StepDetector;
using mimu_plugin::StepSettings;

struct Instance {
  StepSettings settings;
  int node = -1;
  double rate_hz = 0.0;
  std::vector<StepDetector> nodes;
  void reset(std::size_t count, double rate) {
    rate_hz = rate;
    nodes.assign(count, StepDetector(settings, rate));
  }
};

void* create(const char* config, size_t node_count, double rate_hz, char* err, size_t err_size) {
  try {
    std::map<std::string, double> cfg;
    std::string error;
    if (!mimu_plugin::parse_flat_config(
            config, {"node", "lowpass_hz", "threshold_rad_s", "min_interval_s", "steps_per_peak"},
            cfg, error)) {
      mimu_plugin::set_error(err, err_size, error);
      return nullptr;
    }
    auto inst = std::make_unique<Instance>();
    StepSettings& s = inst->settings;
    s.lowpass_hz = mimu_plugin::get(cfg, "lowpass_hz", s.lowpass_hz);
    s.threshold_rad_s = mimu_plugin::get(cfg, "threshold_rad_s", s.threshold_rad_s);
    s.min_interval_s = mimu_plugin::get(cfg, "min_interval_s", s.min_interval_s);
    s.steps_per_peak = mimu_plugin::get(cfg, "steps_per_peak", s.steps_per_peak);
    inst->node = static_cast<int>(mimu_plugin::get(cfg, "node", -1.0));
    if (inst->node < -1 || inst->node >= static_cast<int>(node_count)) {
      mimu_plugin::set_error(err, err_size,
                             "config: node " + std::to_string(inst->node) +
                                 " is not in the chain (" + std::to_string(node_count) + " nodes)");
      return nullptr;
    }
    if (!(rate_hz > 0.0) || !(s.lowpass_hz > 0.0) || s.lowpass_hz >= 0.5 * rate_hz ||
        !(s.min_interval_s > 0.0) || !(s.steps_per_peak > 0.0)) {
      mimu_plugin::set_error(err, err_size,
                             "config: lowpass_hz must be in (0, rate/2), min_interval_s and "
                             "steps_per_peak > 0");
      return nullptr;
    }
    inst->reset(node_count, rate_hz);
    return inst.release();
  } catch (const std::exception& e) {
    mimu_plugin::set_error(err, err_size, e.what());
    return nullptr;
  }
}

int on_frame(void* instance, const mimu_plugin_frame* frame, mimu_plugin_emit_fn emit,
             void* emit_ctx, char* err, size_t err_size) {
  try {
    auto* inst = static_cast<Instance*>(instance);
    if (frame->rate_hz != inst->rate_hz || frame->node_count != inst->nodes.size())
      inst->reset(frame->node_count, frame->rate_hz);
    for (size_t i = 0; i < frame->node_count; ++i) {
      if (inst->node >= 0 && static_cast<int>(i) != inst->node) continue;
      const mimu_plugin_node& n = frame->nodes[i];
      if (n.status != 0) continue;
      const double t = static_cast<double>(frame->time_ns) * 1e-9;
      if (!inst->nodes[i].add(n.gyr, t)) continue;
      const auto node = static_cast<int32_t>(i);
      const mimu_plugin_channel steps{"cadence.steps", node, inst->nodes[i].steps()};
      const mimu_plugin_channel rate{"cadence.steps_per_min", node, inst->nodes[i].steps_per_min()};
      emit(emit_ctx, &steps);
      emit(emit_ctx, &rate);
    }
    return 0;
  } catch (const std::exception& e) {
    mimu_plugin::set_error(err, err_size, e.what());
    return 1;
  }
}

void destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {
    MIMU_PLUGIN_ABI_VERSION,
    "cadence",
    "1.0.0",
    "Steps and cadence (steps/min) from a shank or foot node's gyroscope",
    create,
    on_frame,
    destroy,
};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
