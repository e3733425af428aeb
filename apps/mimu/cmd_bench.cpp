#include "commands.hpp"
namespace mimu::cli {
void add_bench_command(CLI::App&) {}
}
