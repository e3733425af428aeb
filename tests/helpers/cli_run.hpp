// Runs the mimu CLI of this build (MIMU_CLI_PATH) with arguments and
// returns its exit status and its output (stdout and stderr together).
#pragma once

#include <cstdio>
#include <memory>
#include <string>

namespace mimu::test {

struct CliResult {
  int status;
  std::string output;
};

inline CliResult run_cli(const std::string& args) {
  const std::string cmd = std::string(MIMU_CLI_PATH) + " " + args + " 2>&1";
  std::unique_ptr<FILE, int (*)(FILE*)> p(popen(cmd.c_str(), "r"), pclose);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p.get()) != nullptr) out += buf;
  const int status = pclose(p.release());
  return {status, out};
}

}  // namespace mimu::test
