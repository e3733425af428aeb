#include "mimu/hub/plugins/plugin_host.hpp"

#include <dlfcn.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <exception>
#include <set>
#include <stdexcept>
#include <system_error>

namespace mimu::hub {
namespace fs = std::filesystem;

namespace {

constexpr std::size_t kErrSize = 512;

// A plugin's err buffer as a string, even if it forgot the terminating NUL.
std::string message_of(const std::array<char, kErrSize>& err, const char* fallback) {
  const auto end = std::find(err.begin(), err.end(), '\0');
  std::string m(err.begin(), end);
  return m.empty() ? fallback : m;
}

bool inside(const fs::path& file, const fs::path& dir) {
  const auto rel = file.lexically_relative(dir);
  return !rel.empty() && *rel.begin() != ".." && !rel.is_absolute();
}

// Where one on_frame call's emitted values go, and what went wrong with them.
struct EmitContext {
  const std::string* plugin_id;
  std::uint64_t tick;
  std::size_t node_count;
  std::vector<DerivedValue>* out;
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
    c->out->push_back(DerivedValue{*c->plugin_id, ch->name, ch->node, ch->value, c->tick});
  } catch (const std::exception& e) {
    c->error = e.what();
  }
}

void to_c(const math::Vec3<double>& v, double* out) {
  for (int i = 0; i < 3; ++i) out[i] = v[i];
}

}  // namespace

struct PluginHost::Loaded {
  PluginInfo info;
  void* handle = nullptr;
  const mimu_plugin_api* api = nullptr;
  void* instance = nullptr;
  std::size_t node_count = 0;

  ~Loaded() {
    if (instance != nullptr) {
      try {
        api->destroy(instance);
      } catch (...) {
        // Nothing to be done: the library is closed anyway.
      }
    }
    if (handle != nullptr) dlclose(handle);
  }
};

PluginHost::PluginHost(std::vector<fs::path> allowed_dirs) : dirs_(std::move(allowed_dirs)) {}

PluginHost::~PluginHost() = default;

void PluginHost::set_logger(Logger logger) {
  const std::lock_guard lock(mutex_);
  logger_ = std::move(logger);
}

void PluginHost::log(const std::string& message) const {
  if (logger_) {
    logger_(message);
  } else {
    std::fprintf(stderr, "mimu hub: %s\n", message.c_str());
  }
}

fs::path PluginHost::find(const std::string& name) const {
  if (name.empty()) throw std::runtime_error("plugin: empty name");
  if (name.find('/') != std::string::npos || name.find('\\') != std::string::npos ||
      name.find("..") != std::string::npos || name.find('\0') != std::string::npos) {
    throw std::runtime_error(fmt::format(
        "plugin '{}': refused: a plugin is named, not given as a path ('/', '\\' and '..' are "
        "not allowed)",
        name));
  }
  for (const fs::path& dir : dirs_) {
    std::error_code ec;
    const fs::path canon_dir = fs::canonical(dir, ec);
    if (ec) continue;
    for (const std::string& file : {"lib" + name + ".so", name + ".so"}) {
      const fs::path candidate = canon_dir / file;
      if (!fs::is_regular_file(candidate, ec)) continue;
      // A symbolic link must not lead out of the allowed folder.
      const fs::path canon = fs::canonical(candidate, ec);
      if (ec || !inside(canon, canon_dir)) {
        throw std::runtime_error(
            fmt::format("plugin '{}': refused: {} resolves outside the plugin folder {}", name,
                        candidate.string(), canon_dir.string()));
      }
      return canon;
    }
  }
  std::string where;
  for (const fs::path& d : dirs_) where += (where.empty() ? "" : ", ") + d.string();
  throw std::runtime_error(
      fmt::format("plugin '{}': not found (looked for lib{}.so and {}.so in {})", name, name, name,
                  where.empty() ? "no folder" : where));
}

PluginInfo PluginHost::load(const std::string& name, const nlohmann::json& config,
                            std::size_t node_count, double rate_hz) {
  const fs::path path = find(name);
  auto p = std::make_unique<Loaded>();
  p->node_count = node_count;
  // RTLD_LOCAL: two plugins may define the same symbols without clashing.
  p->handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (p->handle == nullptr) {
    const char* e = dlerror();
    throw std::runtime_error(
        fmt::format("plugin '{}': cannot load {}: {}", name, path.string(), e ? e : "?"));
  }
  void* sym = dlsym(p->handle, "mimu_plugin_entry");
  if (sym == nullptr) {
    throw std::runtime_error(
        fmt::format("plugin '{}': {} does not export mimu_plugin_entry (is it a mimu plugin?)",
                    name, path.string()));
  }
  // POSIX guarantees that a data pointer from dlsym converts to a function pointer.
  mimu_plugin_entry_fn entry = nullptr;
  static_assert(sizeof(entry) == sizeof(sym));
  std::memcpy(&entry, &sym, sizeof(entry));
  try {
    p->api = entry();
  } catch (...) {
    throw std::runtime_error(fmt::format("plugin '{}': mimu_plugin_entry threw", name));
  }
  const mimu_plugin_api* api = p->api;
  if (api == nullptr) {
    throw std::runtime_error(fmt::format("plugin '{}': mimu_plugin_entry returned NULL", name));
  }
  if (api->abi_version != MIMU_PLUGIN_ABI_VERSION) {
    throw std::runtime_error(fmt::format("plugin '{}': ABI version {}, but this hub speaks {}",
                                         name, api->abi_version, MIMU_PLUGIN_ABI_VERSION));
  }
  if (api->name == nullptr || api->version == nullptr || api->create == nullptr ||
      api->on_frame == nullptr || api->destroy == nullptr) {
    throw std::runtime_error(fmt::format(
        "plugin '{}': incomplete API table (name, version, create, on_frame and destroy are "
        "required)",
        name));
  }
  std::array<char, kErrSize> err{};
  const std::string cfg = config.is_null() ? "{}" : config.dump();
  try {
    p->instance = api->create(cfg.c_str(), node_count, rate_hz, err.data(), err.size());
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("plugin '{}': create threw: {}", name, e.what()));
  } catch (...) {
    throw std::runtime_error(fmt::format("plugin '{}': create threw", name));
  }
  if (p->instance == nullptr) {
    throw std::runtime_error(
        fmt::format("plugin '{}': create failed: {}", name, message_of(err, "no message")));
  }
  p->info.name = api->name;
  p->info.version = api->version;
  p->info.description = api->description ? api->description : "";
  p->info.path = path.string();
  const std::lock_guard lock(mutex_);
  p->info.id = fmt::format("{}-{}", p->info.name, next_id_++);
  plugins_.push_back(std::move(p));
  return plugins_.back()->info;
}

void PluginHost::unload(const std::string& id) {
  std::unique_ptr<Loaded> victim;
  {
    const std::lock_guard lock(mutex_);
    const auto it = std::find_if(plugins_.begin(), plugins_.end(),
                                 [&](const auto& p) { return p->info.id == id; });
    if (it == plugins_.end()) throw std::runtime_error(fmt::format("plugin '{}': not loaded", id));
    victim = std::move(*it);
    plugins_.erase(it);
  }
  // destroy and dlclose outside the lock: the pipeline keeps running.
}

std::vector<PluginInfo> PluginHost::list() const {
  const std::lock_guard lock(mutex_);
  std::vector<PluginInfo> out;
  for (const auto& p : plugins_) out.push_back(p->info);
  return out;
}

std::vector<std::string> PluginHost::available() const {
  std::set<std::string> names;
  for (const fs::path& dir : dirs_) {
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const fs::path& f = it->path();
      if (f.extension() != ".so" || !it->is_regular_file(ec)) continue;
      std::string stem = f.stem().string();
      if (stem.rfind("lib", 0) == 0 && stem.size() > 3) stem = stem.substr(3);
      names.insert(stem);
    }
  }
  return {names.begin(), names.end()};
}

void PluginHost::process(const Frame& frame, std::vector<DerivedValue>& out,
                         std::vector<std::string>& failures) {
  std::vector<std::unique_ptr<Loaded>> failed;
  {
    const std::lock_guard lock(mutex_);
    if (plugins_.empty()) return;
    nodes_.resize(frame.nodes.size());
    for (std::size_t i = 0; i < frame.nodes.size(); ++i) {
      const NodeFrame& n = frame.nodes[i];
      mimu_plugin_node& c = nodes_[i];
      c.status = static_cast<std::uint8_t>(n.raw.status);
      c.has_mag = n.raw.has_mag ? 1 : 0;
      c.counter = n.raw.counter;
      c.filter_flags = n.filter_flags;
      c.device_time_ns = n.raw.device_time_ns;
      to_c(n.raw.gyr, c.raw_gyr);
      to_c(n.raw.acc, c.raw_acc);
      to_c(n.raw.mag, c.raw_mag);
      to_c(n.gyr, c.gyr);
      to_c(n.acc, c.acc);
      to_c(n.mag, c.mag);
      for (int k = 0; k < 4; ++k) c.quat[k] = n.quat[k];
    }
    const mimu_plugin_frame cf{frame.tick, frame.time_ns, frame.rate_hz, nodes_.size(),
                               nodes_.data()};
    for (auto it = plugins_.begin(); it != plugins_.end();) {
      Loaded& p = **it;
      const std::size_t before = out.size();
      EmitContext ctx{&p.info.id, frame.tick, nodes_.size(), &out, {}};
      std::array<char, kErrSize> err{};
      std::string error;
      try {
        if (p.api->on_frame(p.instance, &cf, emit_value, &ctx, err.data(), err.size()) != 0) {
          error = fmt::format("reported an error: {}", message_of(err, "no message"));
        }
      } catch (const std::exception& e) {
        error = fmt::format("threw an exception: {}", e.what());
      } catch (...) {
        error = "threw an exception of unknown type";
      }
      if (error.empty() && !ctx.error.empty()) error = ctx.error;
      if (error.empty()) {
        ++it;
        continue;
      }
      out.resize(before);  // nothing from a failed call is published
      const std::string message = fmt::format("plugin {} ({}) {} at tick {}; unloaded", p.info.id,
                                              p.info.path, error, frame.tick);
      log(message);
      failures.push_back(message);
      failed.push_back(std::move(*it));
      it = plugins_.erase(it);
    }
  }
  // `failed` is destroyed here, outside the lock.
}

}  // namespace mimu::hub
