#include "mimu/hub/plugins/plugin_service.hpp"

#include <stdexcept>

#include "mimu/hub/acquisition/safe_text.hpp"

namespace mimu::hub {

void check_plugin_name(const std::string& name) {
  if (name.empty() || name.size() > 64 || name.find('/') != std::string::npos ||
      name.find('\\') != std::string::npos || name.find("..") != std::string::npos)
    throw std::runtime_error("plugin name '" + safe_text(name, 64) +
                             "' refused: a plugin is named, never given by path");
}

nlohmann::json BuiltinPlugins::load(const std::string& name, const nlohmann::json& config,
                                    std::size_t, double) {
  check_plugin_name(name);
  Instance in;
  in.name = name;
  if (name == "test_fail") {
    const auto f = config.find("frames");
    if (f == config.end() || !f->is_number_unsigned())
      throw std::runtime_error("test_fail: config field 'frames' must be a non-negative integer");
    in.fail_after = f->get<std::uint64_t>();
  } else if (name != "gyro_norm") {
    throw std::runtime_error("no plugin named '" + name + "' (available: gyro_norm, test_fail)");
  }
  std::lock_guard lock(mutex_);
  in.id = name + "#" + std::to_string(next_id_++);
  instances_.push_back(in);
  return {{"id", in.id}, {"name", in.name}, {"version", "1.0.0"}, {"builtin", true}};
}

void BuiltinPlugins::unload(const std::string& id) {
  std::lock_guard lock(mutex_);
  const auto n = std::erase_if(instances_, [&](const Instance& i) { return i.id == id; });
  if (n == 0) throw std::runtime_error("no loaded plugin with id '" + safe_text(id, 64) + "'");
}

nlohmann::json BuiltinPlugins::list() const {
  std::lock_guard lock(mutex_);
  nlohmann::json a = nlohmann::json::array();
  for (const auto& i : instances_) a.push_back({{"id", i.id}, {"name", i.name}});
  return a;
}

std::vector<std::string> BuiltinPlugins::available() const {
  return {"gyro_norm", "test_fail"};
}

void BuiltinPlugins::process(const Frame& frame, std::vector<ChannelValue>& out,
                             std::vector<std::string>& failures) {
  std::lock_guard lock(mutex_);
  for (auto it = instances_.begin(); it != instances_.end();) {
    ++it->frames;
    if (it->name == "test_fail" && it->frames > it->fail_after) {
      failures.push_back(it->id + ": failed on purpose after " + std::to_string(it->fail_after) +
                         " frames (unloaded)");
      it = instances_.erase(it);
      continue;
    }
    if (it->name == "gyro_norm")
      for (std::size_t n = 0; n < frame.nodes.size(); ++n)
        out.push_back(
            {it->id, "gyro_norm", static_cast<int>(n), frame.nodes[n].gyr.norm(), frame.tick});
    ++it;
  }
}

}  // namespace mimu::hub
