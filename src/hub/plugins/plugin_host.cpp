#include "mimu/hub/plugins/plugin_host.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <optional>
#include <set>
#include <stdexcept>
#include <system_error>
#include <thread>

#include "mimu/hub/plugins/plugin_wire.hpp"

extern char** environ;

namespace mimu::hub {
namespace fs = std::filesystem;
namespace wire = plugin_wire;
using Clock = std::chrono::steady_clock;

namespace {

bool inside(const fs::path& file, const fs::path& dir) {
  const auto rel = file.lexically_relative(dir);
  return !rel.empty() && *rel.begin() != ".." && !rel.is_absolute();
}

void to_c(const math::Vec3<double>& v, double* out) {
  for (int i = 0; i < 3; ++i) out[i] = v[i];
}

fs::path default_host_exe() {
  if (const char* e = std::getenv("MIMU_PLUGIN_HOST"); e != nullptr && *e != '\0') return e;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path beside = self.parent_path() / "mimu-plugin-host";
    if (fs::is_regular_file(beside, ec)) return beside;
  }
#ifdef MIMU_PLUGIN_HOST_BUILD_PATH
  return MIMU_PLUGIN_HOST_BUILD_PATH;
#else
  return "mimu-plugin-host";
#endif
}

// How a process ended, for the log: "killed by signal 11 (Segmentation fault)".
std::string ending(int status) {
  if (WIFSIGNALED(status))
    return fmt::format("killed by signal {} ({})", WTERMSIG(status), strsignal(WTERMSIG(status)));
  if (WIFEXITED(status)) return fmt::format("exited with status {}", WEXITSTATUS(status));
  return "ended";
}

long long ms(std::chrono::nanoseconds d) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(d).count();
}

}  // namespace

// One loaded plugin: its process, the socket to it and what is in flight.
struct PluginHost::Loaded {
  enum class State { kStarting, kRunning, kBackoff };

  PluginInfo info;
  std::string config;
  std::size_t node_count = 0;
  double rate_hz = 0;
  pid_t pid = -1;
  int fd = -1;
  std::string in, out;  // bytes from the process not yet taken, to it not yet sent
  std::deque<std::pair<std::uint64_t, Clock::time_point>> waiting;  // frames sent, unanswered
  State state = State::kStarting;
  Clock::time_point since;  // kStarting: when it started; kBackoff: when to start again
  bool remove = false;

  ~Loaded() {
    close_socket();
    end_process(std::chrono::milliseconds(0));
  }

  void close_socket() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }

  // Waits up to `grace` for the process to end by itself (its socket
  // closed, it destroys the instance), then kills it. Returns how it ended.
  std::string end_process(std::chrono::milliseconds grace) {
    if (pid <= 0) return "ended";
    int status = 0;
    const auto until = Clock::now() + grace;
    for (;;) {
      const pid_t r = ::waitpid(pid, &status, WNOHANG);
      if (r == pid || (r < 0 && errno != EINTR)) break;
      if (Clock::now() >= until) {
        ::kill(pid, SIGKILL);
        while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
        }
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    pid = -1;
    return ending(status);
  }

  // Starts the process and sends it the load request.
  void spawn(const fs::path& exe) {
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0)
      throw std::runtime_error(
          fmt::format("plugin '{}': socketpair: {}", info.name, std::strerror(errno)));
    if (sv[1] == 3) {  // dup2(3, 3) would leave close-on-exec set
      const int moved = ::fcntl(sv[1], F_DUPFD_CLOEXEC, 10);
      ::close(sv[1]);
      sv[1] = moved;
    }
    posix_spawn_file_actions_t fa;
    posix_spawnattr_t attr;
    posix_spawn_file_actions_init(&fa);
    posix_spawnattr_init(&attr);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&fa, 2, 1);  // a plugin's printf goes to the log
    posix_spawn_file_actions_adddup2(&fa, sv[1], 3);
    // Nothing else of the hub's: a client socket the hub closes must not
    // stay open in a plugin's process.
    posix_spawn_file_actions_addclosefrom_np(&fa, 4);
    sigset_t none, defaults;
    sigemptyset(&none);
    sigemptyset(&defaults);
    for (int sig : {SIGTERM, SIGHUP, SIGPIPE, SIGCHLD}) sigaddset(&defaults, sig);
    posix_spawnattr_setsigmask(&attr, &none);
    posix_spawnattr_setsigdefault(&attr, &defaults);
    posix_spawnattr_setpgroup(&attr, 0);  // a terminal's Ctrl-C is the hub's alone
    posix_spawnattr_setflags(
        &attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP);
    const std::string exe_s = exe.string();
    char* argv[] = {const_cast<char*>(exe_s.c_str()), nullptr};
    const int rc = ::posix_spawn(&pid, exe_s.c_str(), &fa, &attr, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&attr);
    ::close(sv[1]);
    if (rc != 0) {
      ::close(sv[0]);
      pid = -1;
      throw std::runtime_error(fmt::format(
          "plugin '{}': cannot start the plugin host process {}: {} (MIMU_PLUGIN_HOST names it)",
          info.name, exe_s, std::strerror(rc)));
    }
    fd = sv[0];
    in.clear();
    out.clear();
    waiting.clear();
    wire::append(out, wire::Type::kLoad,
                 wire::encode_load({info.name, info.path, config, node_count, rate_hz}));
    state = State::kStarting;
    since = Clock::now();
    if (!flush())
      throw std::runtime_error(fmt::format("plugin '{}': its process ended at once", info.name));
  }

  // Sends what it can without blocking; false when the process is gone.
  bool flush() {
    while (!out.empty()) {
      const ssize_t n = ::send(fd, out.data(), out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
      if (n <= 0) return false;
      out.erase(0, static_cast<std::size_t>(n));
    }
    return true;
  }

  // Reads what has arrived without blocking; false when the process is gone.
  bool receive() {
    char buf[16384];
    for (;;) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
      if (n <= 0) return false;
      // A process that floods us is not answering frames: bounded like one.
      if (in.size() + static_cast<std::size_t>(n) > 4 * wire::kMaxBody) return false;
      in.append(buf, static_cast<std::size_t>(n));
    }
  }
};

PluginHost::PluginHost(std::vector<fs::path> allowed_dirs, fs::path host_exe, PluginLimits limits)
    : dirs_(std::move(allowed_dirs)),
      host_exe_(host_exe.empty() ? default_host_exe() : std::move(host_exe)),
      limits_(limits) {}

PluginHost::~PluginHost() {
  // Every process at once: closed sockets tell them to destroy their
  // instance and end; what has not ended within 200 ms is killed (a hung
  // plugin never holds up the hub's exit).
  for (auto& p : plugins_) p->close_socket();
  const auto until = Clock::now() + std::chrono::milliseconds(200);
  for (auto& p : plugins_)
    p->end_process(std::chrono::duration_cast<std::chrono::milliseconds>(
        std::max(Clock::duration::zero(), until - Clock::now())));
}

void PluginHost::set_logger(Logger logger) {
  const std::lock_guard lock(mutex_);
  logger_ = std::move(logger);
}

void PluginHost::set_limits(const PluginLimits& limits) {
  const std::lock_guard lock(mutex_);
  limits_ = limits;
}

void PluginHost::log(const std::string& message) const {
  if (logger_) {
    logger_(message);
  } else {
    std::fprintf(stderr, "mimu hub: %s\n", message.c_str());
  }
}

void PluginHost::report(const std::string& message, std::vector<std::string>& failures) const {
  log(message);
  failures.push_back(message);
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
  PluginLimits limits;
  {
    const std::lock_guard lock(mutex_);
    limits = limits_;
  }
  auto p = std::make_unique<Loaded>();
  p->info.name = name;
  p->info.path = path.string();
  p->config = config.is_null() ? "{}" : config.dump();
  p->node_count = node_count;
  p->rate_hz = rate_hz;
  p->spawn(host_exe_);
  // The process answers the load with the plugin's names or why it failed.
  const auto until = Clock::now() + limits.load_timeout;
  bool alive = true;
  for (;;) {
    std::optional<wire::Message> m;
    try {
      m = wire::take(p->in);
    } catch (const std::exception& e) {
      throw std::runtime_error(fmt::format("plugin '{}': {}", name, e.what()));
    }
    if (m && m->type == wire::Type::kLoaded) {
      const wire::Loaded l = wire::decode_loaded(m->body);
      p->info.name = l.name;
      p->info.version = l.version;
      p->info.description = l.description;
      break;
    }
    if (m && m->type == wire::Type::kLoadFailed) throw std::runtime_error(m->body);
    if (m)
      throw std::runtime_error(fmt::format("plugin '{}': unexpected answer to its load", name));
    if (!alive) {
      p->close_socket();
      throw std::runtime_error(fmt::format("plugin '{}': its process ended while loading ({})",
                                           name, p->end_process(std::chrono::milliseconds(1000))));
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now());
    if (left.count() <= 0)
      throw std::runtime_error(
          fmt::format("plugin '{}': did not load within {} ms", name, limits.load_timeout.count()));
    pollfd pf{p->fd, POLLIN, 0};
    (void)::poll(&pf, 1, static_cast<int>(std::min<long long>(left.count(), 100)));
    alive = p->receive();
  }
  p->state = Loaded::State::kRunning;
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
  // Outside the lock: the pipeline keeps running while the process ends.
  victim->close_socket();
  victim->end_process(std::chrono::milliseconds(200));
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
  std::vector<std::unique_ptr<Loaded>> gone;
  {
    const std::lock_guard lock(mutex_);
    if (plugins_.empty()) return;
    nodes_.resize(frame.nodes.size());
    for (std::size_t i = 0; i < frame.nodes.size(); ++i) {
      const NodeFrame& n = frame.nodes[i];
      mimu_plugin_node& c = nodes_[i];
      c = mimu_plugin_node{};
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
    std::string msg;
    wire::append(msg, wire::Type::kFrame, wire::encode_frame(cf));
    const auto now = Clock::now();

    // A process that died, hung or spoke nonsense: killed, counted, and
    // started again after a back-off, or unloaded after max_restarts.
    const auto restart = [&](Loaded& p, const std::string& what, bool hung) {
      p.close_socket();
      const std::string end = p.end_process(std::chrono::milliseconds(0));
      ++(hung ? p.info.hangs : p.info.crashes);
      p.info.frames_skipped += p.waiting.size();
      p.waiting.clear();
      std::string message = fmt::format("plugin {} ({}) {} at tick {} (its process {})", p.info.id,
                                        p.info.path, what, frame.tick, end);
      if (p.info.restarts >= limits_.max_restarts) {
        message += fmt::format("; unloaded after {} restarts", p.info.restarts);
        p.remove = true;
      } else {
        auto backoff = limits_.first_backoff * (1u << std::min<std::uint64_t>(p.info.restarts, 16));
        backoff = std::min(backoff, limits_.max_backoff);
        message += fmt::format("; restarting in {} ms", backoff.count());
        p.state = Loaded::State::kBackoff;
        p.since = now + backoff;
      }
      report(message, failures);
    };
    // Takes the process's answers: values go out with their own tick.
    const auto take_answers = [&](Loaded& p) {
      const bool alive = p.receive();
      try {
        while (auto m = wire::take(p.in)) {
          if (p.state == Loaded::State::kStarting) {
            if (m->type == wire::Type::kLoaded) {
              p.state = Loaded::State::kRunning;
              continue;
            }
            if (m->type == wire::Type::kLoadFailed) {
              report(fmt::format("plugin {} ({}) failed to load again: {}; unloaded", p.info.id,
                                 p.info.path, m->body),
                     failures);
              p.remove = true;
              return;
            }
          }
          if (m->type != wire::Type::kValues || p.state != Loaded::State::kRunning)
            throw std::runtime_error("an unexpected message");
          wire::Values v = wire::decode_values(m->body, p.node_count);
          while (!p.waiting.empty() && p.waiting.front().first <= v.tick) p.waiting.pop_front();
          if (!v.error.empty()) {
            report(fmt::format("plugin {} ({}) {} at tick {}; unloaded", p.info.id, p.info.path,
                               v.error, v.tick),
                   failures);
            p.remove = true;
            return;
          }
          for (auto& e : v.values)
            out.push_back(DerivedValue{p.info.id, std::move(e.name), e.node, e.value, v.tick});
        }
      } catch (const std::exception& e) {
        return restart(p, fmt::format("sent a malformed message ({})", e.what()), false);
      }
      if (!alive) restart(p, "crashed", false);
    };

    for (auto& pp : plugins_) {
      Loaded& p = *pp;
      if (p.state == Loaded::State::kBackoff) {
        if (now < p.since) {
          ++p.info.frames_skipped;
          continue;
        }
        ++p.info.restarts;
        try {
          p.spawn(host_exe_);
        } catch (const std::exception& e) {
          report(fmt::format("plugin {}: {}; unloaded", p.info.id, e.what()), failures);
          p.remove = true;
          continue;
        }
      }
      if (p.state == Loaded::State::kStarting) {
        take_answers(p);
        if (p.remove || p.state == Loaded::State::kBackoff) continue;
        if (p.state == Loaded::State::kStarting) {
          if (now - p.since > limits_.load_timeout) restart(p, "did not load again", true);
          ++p.info.frames_skipped;
          continue;
        }
      }
      take_answers(p);
      if (p.remove || p.state != Loaded::State::kRunning) continue;
      if (!p.waiting.empty() && now - p.waiting.front().second > limits_.watchdog) {
        restart(p,
                fmt::format("did not return from on_frame within {} ms (hung)",
                            ms(now - p.waiting.front().second)),
                true);
        continue;
      }
      if (p.waiting.size() >= limits_.queue_frames) {
        ++p.info.frames_skipped;  // behind: it gets the newest frames when it catches up
        continue;
      }
      p.out += msg;
      p.waiting.emplace_back(frame.tick, now);
      if (!p.flush()) restart(p, "crashed", false);
    }

    // This frame's values from the plugins that keep up, within reply_wait.
    const auto deadline = now + limits_.reply_wait;
    for (;;) {
      std::vector<pollfd> fds;
      std::vector<Loaded*> who;
      for (auto& pp : plugins_) {
        Loaded& p = *pp;
        if (p.remove || p.state != Loaded::State::kRunning || p.waiting.size() != 1 ||
            p.waiting.front().first != frame.tick)
          continue;
        fds.push_back({p.fd, POLLIN, 0});
        who.push_back(&p);
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::microseconds>(deadline - Clock::now());
      if (fds.empty() || left.count() <= 0) break;
      const timespec ts{static_cast<time_t>(left.count() / 1000000),
                        static_cast<long>(left.count() % 1000000) * 1000};
      if (::ppoll(fds.data(), fds.size(), &ts, nullptr) <= 0) break;
      for (std::size_t i = 0; i < fds.size(); ++i)
        if (fds[i].revents != 0) take_answers(*who[i]);
    }

    for (auto it = plugins_.begin(); it != plugins_.end();) {
      if ((*it)->remove) {
        gone.push_back(std::move(*it));
        it = plugins_.erase(it);
      } else {
        ++it;
      }
    }
  }
  // `gone` is destroyed here, outside the lock (their processes killed).
}

}  // namespace mimu::hub
