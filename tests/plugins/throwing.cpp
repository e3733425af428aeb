// A test plugin that lets C++ exceptions escape (which a plugin must not do):
// from create when the config has "throw_in_create", otherwise from on_frame
// at the second frame. The hub must catch both and go on.
#include <cstring>
#include <stdexcept>

#include "mimu/hub/plugins/plugin_abi.h"

namespace {

struct Instance {
  unsigned frames = 0;
};

void* create(const char* config, size_t, double, char*, size_t) {
  if (std::strstr(config, "\"throw_in_create\"") != nullptr)
    throw std::runtime_error("throwing: thrown from create");
  return new Instance;
}

int on_frame(void* instance, const mimu_plugin_frame*, mimu_plugin_emit_fn, void*, char*, size_t) {
  auto* inst = static_cast<Instance*>(instance);
  if (++inst->frames == 2) throw std::runtime_error("throwing: thrown from on_frame");
  return 0;
}

void destroy(void* instance) {
  delete static_cast<Instance*>(instance);
}

const mimu_plugin_api kApi = {
    MIMU_PLUGIN_ABI_VERSION, "throwing", "0.1", "throws on purpose", create, on_frame, destroy};

}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
