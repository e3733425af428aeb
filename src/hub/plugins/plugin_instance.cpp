#include "mimu/hub/plugins/plugin_instance.hpp"

#include <dlfcn.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <exception>
#include <stdexcept>

namespace mimu::hub {

namespace {

constexpr std::size_t kErrSize = 512;

// A plugin's err buffer as a string, even if it forgot the terminating NUL.
std::string message_of(const std::array<char, kErrSize>& err, const char* fallback) {
  const auto end = std::find(err.begin(), err.end(), '\0');
  std::string m(err.begin(), end);
  return m.empty() ? fallback : m;
}

// Where one on_frame call's emitted values go, and what went wrong with them.
struct EmitContext {
  std::size_t node_count;
  std::vector<EmittedValue>* out;
  std::string error;
};

extern "C" void emit_value(void* ctx, const mimu_plugin_channel* ch) {
  auto* c = static_cast<EmitContext*>(ctx);
  if (!c->error.empty()) return;
  if (ch == nullptr || ch->name == nullptr || ch->name[0] == '\0') {
    c->error = "emitted a channel without a name";
    return;
  }
  if (ch->node < -1 || ch->node >= static_cast<std::int64_t>(c->node_count)) {
    c->error = fmt::format("emitted channel '{}' for node {}, but the chain has {} nodes", ch->name,
                           ch->node, c->node_count);
    return;
  }
  try {
    c->out->push_back(EmittedValue{ch->name, ch->node, ch->value});
  } catch (const std::exception& e) {
    c->error = e.what();
  }
}

}  // namespace

PluginInstance::PluginInstance(const std::string& name, const std::string& path,
                               const std::string& config_json, std::size_t node_count,
                               double rate_hz)
    : node_count_(node_count) {
  // RTLD_LOCAL: two plugins may define the same symbols without clashing.
  handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle_ == nullptr) {
    const char* e = dlerror();
    throw std::runtime_error(
        fmt::format("plugin '{}': cannot load {}: {}", name, path, e ? e : "?"));
  }
  try {
    void* sym = dlsym(handle_, "mimu_plugin_entry");
    if (sym == nullptr) {
      throw std::runtime_error(fmt::format(
          "plugin '{}': {} does not export mimu_plugin_entry (is it a mimu plugin?)", name, path));
    }
    // POSIX guarantees that a data pointer from dlsym converts to a function pointer.
    mimu_plugin_entry_fn entry = nullptr;
    static_assert(sizeof(entry) == sizeof(sym));
    std::memcpy(&entry, &sym, sizeof(entry));
    try {
      api_ = entry();
    } catch (...) {
      throw std::runtime_error(fmt::format("plugin '{}': mimu_plugin_entry threw", name));
    }
    if (api_ == nullptr) {
      throw std::runtime_error(fmt::format("plugin '{}': mimu_plugin_entry returned NULL", name));
    }
    if (api_->abi_version != MIMU_PLUGIN_ABI_VERSION) {
      throw std::runtime_error(fmt::format("plugin '{}': ABI version {}, but this hub speaks {}",
                                           name, api_->abi_version, MIMU_PLUGIN_ABI_VERSION));
    }
    if (api_->name == nullptr || api_->version == nullptr || api_->create == nullptr ||
        api_->on_frame == nullptr || api_->destroy == nullptr) {
      throw std::runtime_error(fmt::format(
          "plugin '{}': incomplete API table (name, version, create, on_frame and destroy are "
          "required)",
          name));
    }
    std::array<char, kErrSize> err{};
    try {
      instance_ = api_->create(config_json.c_str(), node_count, rate_hz, err.data(), err.size());
    } catch (const std::exception& e) {
      throw std::runtime_error(fmt::format("plugin '{}': create threw: {}", name, e.what()));
    } catch (...) {
      throw std::runtime_error(fmt::format("plugin '{}': create threw", name));
    }
    if (instance_ == nullptr) {
      throw std::runtime_error(
          fmt::format("plugin '{}': create failed: {}", name, message_of(err, "no message")));
    }
  } catch (...) {
    dlclose(handle_);
    throw;
  }
}

PluginInstance::~PluginInstance() {
  if (instance_ != nullptr) {
    try {
      api_->destroy(instance_);
    } catch (...) {
      // Nothing to be done: the library is closed anyway.
    }
  }
  if (handle_ != nullptr) dlclose(handle_);
}

std::string PluginInstance::on_frame(const mimu_plugin_frame& frame,
                                     std::vector<EmittedValue>& out) {
  out.clear();
  EmitContext ctx{node_count_, &out, {}};
  std::array<char, kErrSize> err{};
  std::string error;
  try {
    if (api_->on_frame(instance_, &frame, emit_value, &ctx, err.data(), err.size()) != 0)
      error = fmt::format("reported an error: {}", message_of(err, "no message"));
  } catch (const std::exception& e) {
    error = fmt::format("threw an exception: {}", e.what());
  } catch (...) {
    error = "threw an exception of unknown type";
  }
  if (error.empty() && !ctx.error.empty()) error = ctx.error;
  if (!error.empty()) out.clear();  // nothing from a failed call is published
  return error;
}

}  // namespace mimu::hub
