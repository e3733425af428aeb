#include "commands.hpp"
namespace mimu::cli {
void add_tune_command(CLI::App&) {}
}
