// A test plugin that fails on purpose: create fails when the config says
// {"fail_create": 1}; otherwise on_frame emits "failing.count" and returns an
// error at frame `fail_at` (config, default 3).
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "mimu/hub/plugins/plugin_abi.h"

namespace {

struct Instance {
  unsigned frames = 0;
  unsigned fail_at = 3;
};

void* create(const char* config, size_t, double, char* err, size_t err_size) {
  if (std::strstr(config, "\"fail_create\"") != nullptr) {
    std::snprintf(err, err_size, "failing: asked to fail in create");
    return nullptr;
  }
  auto* inst = new Instance;
  if (const char* p = std::strstr(config, "\"fail_at\":"))
    inst->fail_at = static_cast<unsigned>(std::strtoul(p + 10, nullptr, 10));
  return inst;
}

int on_frame(void* instance, const mimu_plugin_frame*, mimu_plugin_emit_fn emit, void* ctx,
             char* err, size_t err_size) {
  auto* inst = static_cast<Instance*>(instance);
  ++inst->frames;
  const mimu_plugin_channel c{"failing.count", -1, static_cast<double>(inst->frames)};
  emit(ctx, &c);
  if (inst->frames == inst->fail_at) {
    std::snprintf(err, err_size, "failing: sensor fusion went wrong at frame %u", inst->frames);
    return 7;
  }
  return 0;
}

void destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {
    MIMU_PLUGIN_ABI_VERSION, "failing", "0.1", "fails on purpose", create, on_frame, destroy};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
