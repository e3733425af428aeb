// mimu client: a client of the hub's protocol (docs/protocol.md). Prints
// the hub's status, sends one control request, or subscribes to a stream
// and prints or records (CSV) what it receives.
#include <fmt/format.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <fstream>

#include "commands.hpp"
#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/server/hub_client.hpp"
#include "mimu/hub/server/token.hpp"

namespace mimu::cli {

namespace {

std::atomic<bool> g_client_stop{false};
void on_client_signal(int) {
  g_client_stop = true;
}

struct ClientArgs {
  std::string host = "127.0.0.1";
  int port = 7878;
  std::string token_file;
  bool status = false;
  std::string op;
  std::string op_args = "{}";
  std::string stream = "orientation";
  std::vector<int> nodes;
  unsigned decimation = 100;
  double duration = 0;
  std::uint64_t count = 0;
  std::string record;
  bool quiet = false;
};

void write_csv_header(std::FILE* f, const std::string& stream) {
  std::fprintf(f,
               "subscription,tick,time_ns,client_receive_ns,node,status,fresh,has_mag,counter,"
               "device_time_ns,receive_time_ns,");
  if (stream == "orientation")
    std::fprintf(f, "qw,qx,qy,qz,filter_flags\n");
  else
    std::fprintf(f, "gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n");
}

int run_client(const ClientArgs& a) {
  hub::ClientOptions co;
  co.host = a.host;
  if (a.port < 1 || a.port > 65535) throw std::invalid_argument("--port: 1 to 65535");
  co.port = static_cast<std::uint16_t>(a.port);
  if (!a.token_file.empty()) co.token = hub::read_token_file(a.token_file);
  co.name = "mimu client";
  hub::HubClient c(co);
  if (a.status) {
    fmt::print("{}\n", c.request("status").dump(2));
    return 0;
  }
  if (!a.op.empty()) {
    auto fields = nlohmann::json::parse(a.op_args, nullptr, false);
    if (!fields.is_object()) throw std::invalid_argument("--args: not a JSON object");
    const auto r = c.request(a.op, fields);
    fmt::print("{}\n", r.dump(2));
    return r.value("ok", false) ? 0 : 1;
  }
  std::FILE* out = nullptr;
  if (!a.record.empty()) {
    out = std::fopen(a.record.c_str(), "w");
    if (!out) throw std::runtime_error(a.record + ": cannot create");
    if (a.stream != "derived")
      write_csv_header(out, a.stream);
    else
      std::fprintf(out, "tick,time_ns,source,name,node,value\n");
  }
  c.subscribe(a.stream, a.nodes, a.decimation);
  std::signal(SIGINT, on_client_signal);
  std::signal(SIGTERM, on_client_signal);
  const auto t0 = std::chrono::steady_clock::now();
  std::uint64_t received = 0, dropped = 0;
  while (!g_client_stop) {
    if (a.duration > 0 &&
        std::chrono::steady_clock::now() - t0 >= std::chrono::duration<double>(a.duration))
      break;
    if (a.count > 0 && received >= a.count) break;
    auto m = c.next(std::chrono::milliseconds(100));
    if (!m) continue;
    const std::int64_t now = hub::hub_now_ns();
    if (m->type == hub::proto::MsgType::kData) {
      const auto d = hub::proto::decode_data(m->payload);
      ++received;
      dropped = d.dropped;
      for (const auto& n : d.nodes) {
        if (out) {
          std::fprintf(out, "%u,%llu,%lld,%lld,%u,%u,%d,%d,%u,%lld,%lld", d.subscription,
                       static_cast<unsigned long long>(d.tick), static_cast<long long>(d.time_ns),
                       static_cast<long long>(now), n.index, static_cast<unsigned>(n.status),
                       n.fresh, n.has_mag, n.counter, static_cast<long long>(n.device_time_ns),
                       static_cast<long long>(n.receive_time_ns));
          const int k = d.stream == hub::proto::Stream::kOrientation ? 4 : 9;
          for (int i = 0; i < k; ++i) std::fprintf(out, ",%.7g", static_cast<double>(n.v[i]));
          if (k == 4) std::fprintf(out, ",%u", n.filter_flags);
          std::fprintf(out, "\n");
        }
      }
      if (!a.quiet && !out) {
        std::string line =
            fmt::format("tick {:>8} {:>6.0f} Hz dropped {}:", d.tick, d.rate_hz, d.dropped);
        for (const auto& n : d.nodes) {
          if (d.stream == hub::proto::Stream::kOrientation)
            line +=
                fmt::format(" [{:+.3f} {:+.3f} {:+.3f} {:+.3f}]", n.v[0], n.v[1], n.v[2], n.v[3]);
          else
            line += fmt::format(" [g {:+.2f} {:+.2f} {:+.2f}]", n.v[0], n.v[1], n.v[2]);
          if (n.status != hub::NodeStatus::kOk)
            line += fmt::format("(status {})", static_cast<int>(n.status));
        }
        fmt::print("{}\n", line);
      }
    } else if (m->type == hub::proto::MsgType::kDerived) {
      ++received;
      const auto j = nlohmann::json::parse(m->payload, nullptr, false);
      if (out && j.is_object()) {
        for (const auto& v : j["values"])
          std::fprintf(out, "%llu,%lld,%s,%s,%d,%.9g\n", j["tick"].get<unsigned long long>(),
                       j["time_ns"].get<long long>(), v["source"].get<std::string>().c_str(),
                       v["name"].get<std::string>().c_str(), v["node"].get<int>(),
                       v["value"].get<double>());
      } else if (!a.quiet) {
        fmt::print("{}\n", m->payload);
      }
    } else if (!a.quiet) {
      fmt::print("{}\n", m->payload);
    }
  }
  if (out) std::fclose(out);
  fmt::print(stderr, "mimu client: received {} messages, hub dropped {} for this client\n",
             received, dropped);
  return 0;
}

}  // namespace

void add_client_command(CLI::App& app) {
  auto a = std::make_shared<ClientArgs>();
  CLI::App* cmd = app.add_subcommand(
      "client",
      "Connect to a hub: status, one request, or print/record a stream (docs/protocol.md)");
  cmd->add_option("--host", a->host, "Hub address")->capture_default_str();
  cmd->add_option("--port", a->port, "Hub port")->capture_default_str();
  cmd->add_option("--token-file", a->token_file, "The hub's token (needed to change the hub)");
  cmd->add_flag("--status", a->status, "Print the hub's status and exit");
  cmd->add_option("--op", a->op, "Send one request (e.g. set_rate, stop, record_start) and exit");
  cmd->add_option("--args", a->op_args, "The request's fields, JSON (e.g. '{\"rate\": 100}')")
      ->capture_default_str();
  cmd->add_option("--stream", a->stream, "raw | calibrated | orientation | derived")
      ->check(CLI::IsMember({"raw", "calibrated", "orientation", "derived"}))
      ->capture_default_str();
  cmd->add_option("--nodes", a->nodes, "Node indices (default: all)");
  cmd->add_option("--decimation", a->decimation, "Every Nth frame")->capture_default_str();
  cmd->add_option("--duration", a->duration, "Stop after S seconds");
  cmd->add_option("--count", a->count, "Stop after N messages");
  cmd->add_option("--record", a->record, "Write what arrives to this CSV file");
  cmd->add_flag("--quiet", a->quiet, "Print nothing per message");
  cmd->callback([a] {
    const int rc = run_client(*a);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace mimu::cli
