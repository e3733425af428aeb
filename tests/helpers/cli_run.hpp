// Runs a command, or the mimu CLI of this build (MIMU_CLI_PATH), and returns
// its exit status and its output (stdout and stderr together).
#pragma once

#include <cstdio>
#include <memory>
#include <string>

namespace mimu::test {

struct CliResult {
  int status;
  std::string output;
};

/// Runs a shell command and returns its exit status and its output (stdout
/// and stderr together).
inline CliResult run_command(const std::string& cmd) {
  std::unique_ptr<FILE, int (*)(FILE*)> p(popen((cmd + " 2>&1").c_str(), "r"), pclose);
  std::string out;
  char buf[512];
  while (p && std::fgets(buf, sizeof buf, p.get()) != nullptr) out += buf;
  const int status = p ? pclose(p.release()) : -1;
  return {status, out};
}

/// The same for the mimu CLI of this build with `args`.
inline CliResult run_cli(const std::string& args) {
  return run_command(std::string(MIMU_CLI_PATH) + " " + args);
}

}  // namespace mimu::test
