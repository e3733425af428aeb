// mimu-plugin-host: runs one hub plugin in a process of its own, so that a
// plugin that crashes or hangs takes down only this process; the hub
// (src/hub/plugins/plugin_host.cpp) watches it, counts it and starts
// another. The hub starts it with its end of an AF_UNIX stream socket as
// descriptor 3 and speaks plugin_wire.hpp over it: one load, then frames,
// each answered with that frame's values. It ends when the hub closes the
// socket, when the hub dies, or after a plugin error.
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "mimu/hub/plugins/plugin_instance.hpp"
#include "mimu/hub/plugins/plugin_wire.hpp"

namespace wire = mimu::hub::plugin_wire;

namespace {

constexpr int kFd = 3;

bool send_all(const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::send(kFd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += static_cast<std::size_t>(n);
  }
  return true;
}

bool reply(wire::Type t, const std::string& body) {
  std::string out;
  wire::append(out, t, body);
  return send_all(out);
}

int run() {
  std::unique_ptr<mimu::hub::PluginInstance> plugin;
  std::size_t nodes = 0;
  std::string in;
  char buf[65536];
  wire::FrameView frame;
  std::vector<mimu::hub::EmittedValue> values;
  for (;;) {
    const ssize_t n = ::recv(kFd, buf, sizeof buf, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return 0;  // the hub closed its end, or is gone
    in.append(buf, static_cast<std::size_t>(n));
    while (auto m = wire::take(in)) {
      if (m->type == wire::Type::kLoad) {
        if (plugin) return 2;
        const wire::Load l = wire::decode_load(m->body);
        try {
          plugin = std::make_unique<mimu::hub::PluginInstance>(l.name, l.path, l.config,
                                                               l.node_count, l.rate_hz);
        } catch (const std::exception& e) {
          reply(wire::Type::kLoadFailed, e.what());
          return 0;
        }
        nodes = l.node_count;
        if (!reply(wire::Type::kLoaded,
                   wire::encode_loaded({plugin->name(), plugin->version(), plugin->description()})))
          return 0;
      } else if (m->type == wire::Type::kFrame) {
        if (!plugin) return 2;
        wire::decode_frame(m->body, frame);
        if (frame.frame.node_count != nodes) return 2;
        wire::Values v;
        v.tick = frame.frame.tick;
        v.error = plugin->on_frame(frame.frame, values);
        v.values.swap(values);
        if (!reply(wire::Type::kValues, wire::encode_values(v))) return 0;
        values.swap(v.values);
        if (!v.error.empty()) return 0;  // the hub unloads a plugin that failed
      } else {
        return 2;
      }
    }
  }
}

}  // namespace

int main() {
  // Gone with the hub, even if the hub is killed.
  (void)::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() == 1) return 1;
  // A terminal's Ctrl-C is the hub's to handle; the hub ends this process.
  std::signal(SIGINT, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
  try {
    return run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mimu-plugin-host: %s\n", e.what());
    return 2;
  }
}
