// The tremor/vibration plugin: per node, every hop, publishes
//   tremor.freq_hz     dominant frequency in the band (Hz)
//   tremor.power       gyroscope power in the band, (rad/s)^2
//   tremor.band_ratio  band power / total power of the window (0..1)
// from the calibrated gyroscope. Config (all optional): window_s, hop_s,
// f_min_hz, f_max_hz, step_hz.
#include <exception>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../common/flat_config.hpp"
#include "mimu/hub/plugins/plugin_abi.h"
#include "tremor_analyser.hpp"

namespace {

using mimu_plugin::TremorAnalyser;
using mimu_plugin::TremorSettings;

struct Instance {
  TremorSettings settings;
  double rate_hz = 0.0;
  std::vector<TremorAnalyser> nodes;

  void reset(std::size_t count, double rate) {
    rate_hz = rate;
    nodes.clear();
    for (std::size_t i = 0; i < count; ++i)
      nodes.emplace_back(settings, rate, static_cast<double>(i) / static_cast<double>(count));
  }
};

void* create(const char* config, size_t node_count, double rate_hz, char* err, size_t err_size) {
  try {
    std::map<std::string, double> cfg;
    std::string error;
    if (!mimu_plugin::parse_flat_config(
            config, {"window_s", "hop_s", "f_min_hz", "f_max_hz", "step_hz"}, cfg, error)) {
      mimu_plugin::set_error(err, err_size, error);
      return nullptr;
    }
    auto inst = std::make_unique<Instance>();
    TremorSettings& s = inst->settings;
    s.window_s = mimu_plugin::get(cfg, "window_s", s.window_s);
    s.hop_s = mimu_plugin::get(cfg, "hop_s", s.hop_s);
    s.f_min_hz = mimu_plugin::get(cfg, "f_min_hz", s.f_min_hz);
    s.f_max_hz = mimu_plugin::get(cfg, "f_max_hz", s.f_max_hz);
    s.step_hz = mimu_plugin::get(cfg, "step_hz", s.step_hz);
    if (!(s.window_s > 0.0 && s.hop_s > 0.0 && s.step_hz > 0.0 && s.f_min_hz > 0.0 &&
          s.f_max_hz > s.f_min_hz)) {
      mimu_plugin::set_error(err, err_size,
                             "config: window_s, hop_s, step_hz and f_min_hz must be > 0 and "
                             "f_max_hz > f_min_hz");
      return nullptr;
    }
    if (!(rate_hz > 0.0)) {
      mimu_plugin::set_error(err, err_size, "the node rate must be positive");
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
    // A rate change (the hub's presets) restarts the windows at the new rate.
    if (frame->rate_hz != inst->rate_hz || frame->node_count != inst->nodes.size())
      inst->reset(frame->node_count, frame->rate_hz);
    for (size_t i = 0; i < frame->node_count; ++i) {
      const mimu_plugin_node& n = frame->nodes[i];
      if (n.status != 0) continue;  // missing or corrupt: no sample to add
      if (!inst->nodes[i].add(n.gyr)) continue;
      const auto& r = inst->nodes[i].result();
      const auto node = static_cast<int32_t>(i);
      const mimu_plugin_channel freq{"tremor.freq_hz", node, r.freq_hz};
      const mimu_plugin_channel power{"tremor.power", node, r.power};
      const mimu_plugin_channel ratio{"tremor.band_ratio", node, r.band_ratio()};
      emit(emit_ctx, &freq);
      emit(emit_ctx, &power);
      emit(emit_ctx, &ratio);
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
    "tremor",
    "1.0.0",
    "Dominant frequency and power of tremor/vibration in 3-12 Hz per node, from the gyroscope",
    create,
    on_frame,
    destroy,
};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
