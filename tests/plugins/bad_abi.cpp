// A test plugin built for another ABI version: the hub must refuse it before
// calling anything but the entry point.
#include "mimu/hub/plugins/plugin_abi.h"

namespace {
const mimu_plugin_api kApi = {
    MIMU_PLUGIN_ABI_VERSION + 98, "bad_abi", "0.1", "wrong ABI", nullptr, nullptr, nullptr};
}  // namespace

extern "C" MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) {
  return &kApi;
}
