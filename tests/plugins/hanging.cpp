// A test plugin that hangs on purpose: on_frame emits "hanging.count" and,
// at frame `hang_at` (config, default 5) of this instance, never returns
// (it sleeps for good, as a deadlocked plugin would). The hub's watchdog
// must kill its process, count it and start the plugin again.
#include <unistd.h>

#include <cstdlib>
#include <cstring>

#include "mimu/hub/plugins/plugin_abi.h"

namespace {

struct Instance {
  unsigned frames = 0;
  unsigned hang_at = 5;
};

void* create(const char* config, size_t, double, char*, size_t) {
  auto* inst = new Instance;
  if (const char* p = std::strstr(config, "\"hang_at\":"))
    inst->hang_at = static_cast<unsigned>(std::strtoul(p + 10, nullptr, 10));
  return inst;
}

int on_frame(void* instance, const mimu_plugin_frame*, mimu_plugin_emit_fn emit, void* ctx, char*,
             size_t) {
  auto* inst = static_cast<Instance*>(instance);
  if (++inst->frames == inst->hang_at)
    for (;;) ::pause();
  const mimu_plugin_channel ch{"hanging.count", -1, static_cast<double>(inst->frames)};
  emit(ctx, &ch);
  return 0;
}

void destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {MIMU_PLUGIN_ABI_VERSION,
                              "hanging",
                              "0.1",
                              "hangs in on_frame on purpose",
                              create,
                              on_frame,
                              destroy};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
