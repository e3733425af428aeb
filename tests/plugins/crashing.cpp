// A test plugin that crashes its process on purpose: on_frame emits
// "crashing.count" and, at frame `crash_at` (config, default 5) of this
// instance, writes through a null pointer (a segmentation fault). The hub
// must count it, start the plugin again and go on.
#include <csignal>
#include <cstdlib>
#include <cstring>

#include "mimu/hub/plugins/plugin_abi.h"

namespace {

struct Instance {
  unsigned frames = 0;
  unsigned crash_at = 5;
};

void* create(const char* config, size_t, double, char*, size_t) {
  auto* inst = new Instance;
  if (const char* p = std::strstr(config, "\"crash_at\":"))
    inst->crash_at = static_cast<unsigned>(std::strtoul(p + 11, nullptr, 10));
  return inst;
}

int on_frame(void* instance, const mimu_plugin_frame*, mimu_plugin_emit_fn emit, void* ctx, char*,
             size_t) {
  auto* inst = static_cast<Instance*>(instance);
  if (++inst->frames == inst->crash_at) {
    // A real segmentation fault, as a plugin bug makes one (volatile: the
    // compiler may not remove the store).
    volatile int* volatile p = nullptr;
    *p = 1;
    std::raise(SIGSEGV);  // in case the store was somehow survived
  }
  const mimu_plugin_channel ch{"crashing.count", -1, static_cast<double>(inst->frames)};
  emit(ctx, &ch);
  return 0;
}

void destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {MIMU_PLUGIN_ABI_VERSION,
                              "crashing",
                              "0.1",
                              "crashes its process on purpose",
                              create,
                              on_frame,
                              destroy};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
