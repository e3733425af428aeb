/* The hub's plugin C ABI, version 1. A plugin is a shared object
 * exporting one symbol, `mimu_plugin_entry`, returning a pointer to a static
 * mimu_plugin_api. The hub checks abi_version before calling anything else.
 * All strings are UTF-8 and NUL-terminated; nothing crosses the boundary as a
 * C++ type, so a plugin may be built with any compiler. */
#ifndef MIMU_HUB_PLUGIN_ABI_H
#define MIMU_HUB_PLUGIN_ABI_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define MIMU_PLUGIN_ABI_VERSION 1u

/* One node's data in one frame. Status follows mimu::hub::NodeStatus
 * (0 ok, 1 missing, 2 late, 3 corrupt); values are meaningful only when 0. */
typedef struct mimu_plugin_node {
  uint8_t status;
  uint8_t has_mag;
  uint16_t counter;
  uint32_t filter_flags; /* mimu::fusion::SampleFlag bits of this step */
  int64_t device_time_ns;
  double raw_gyr[3], raw_acc[3], raw_mag[3]; /* SI units, before calibration */
  double gyr[3], acc[3], mag[3];             /* calibrated (Eq. 4-6) */
  double quat[4];                            /* w, x, y, z: sensor to ENU */
} mimu_plugin_node;

/* One sync tick across the chain. */
typedef struct mimu_plugin_frame {
  uint64_t tick;
  int64_t time_ns; /* hub time of the tick */
  double rate_hz;  /* current node rate */
  size_t node_count;
  const mimu_plugin_node* nodes;
} mimu_plugin_frame;

/* A derived channel value a plugin publishes: `name` is per plugin, e.g.
 * "tremor.freq_hz"; `node` is the node index or -1 for a chain-wide value. */
typedef struct mimu_plugin_channel {
  const char* name;
  int32_t node;
  double value;
} mimu_plugin_channel;

/* Called by the plugin from inside on_frame to publish values for this frame.
 * The hub copies the name and value before emit returns; the channel may live
 * on the plugin's stack. Only valid during the on_frame call it was given to. */
typedef void (*mimu_plugin_emit_fn)(void* emit_ctx, const mimu_plugin_channel* channel);

typedef struct mimu_plugin_api {
  uint32_t abi_version; /* MIMU_PLUGIN_ABI_VERSION */
  const char* name;     /* short, unique: "tremor" */
  const char* version;  /* the plugin's own version: "1.0.0" */
  const char* description;
  /* config_json: the JSON object the client sent (or "{}"). Returns an opaque
   * instance, or NULL with a message written to err (err_size bytes). */
  void* (*create)(const char* config_json, size_t node_count, double rate_hz, char* err,
                  size_t err_size);
  /* Returns 0 on success; non-zero means failure, with a message in err: the
   * hub then unloads the plugin, logs the message and goes on. Called from the
   * hub's pipeline thread once per tick (up to 1 kHz): it must not block, and
   * must not let a C++ exception escape (catch and return non-zero; the hub
   * also catches, but an exception crossing a C boundary is not portable). */
  int (*on_frame)(void* instance, const mimu_plugin_frame* frame, mimu_plugin_emit_fn emit,
                  void* emit_ctx, char* err, size_t err_size);
  void (*destroy)(void* instance);
} mimu_plugin_api;

typedef const mimu_plugin_api* (*mimu_plugin_entry_fn)(void);

/* Marks the entry point as exported even when the plugin is built with
 * -fvisibility=hidden (recommended: only the entry point is then visible):
 *   MIMU_PLUGIN_EXPORT const mimu_plugin_api* mimu_plugin_entry(void) { ... } */
#if defined(__GNUC__) || defined(__clang__)
#define MIMU_PLUGIN_EXPORT __attribute__((visibility("default")))
#else
#define MIMU_PLUGIN_EXPORT
#endif

#ifdef __cplusplus
}
#endif

#endif /* MIMU_HUB_PLUGIN_ABI_H */
