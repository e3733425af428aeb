#include "mimu/hub/server/token.hpp"

#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <stdexcept>

namespace mimu::hub {

std::string generate_token() {
  std::random_device rd;
  static const char* hex = "0123456789abcdef";
  std::string t;
  for (int i = 0; i < 4; ++i) {
    const std::uint32_t v = rd();
    for (int k = 0; k < 8; ++k) t.push_back(hex[(v >> (4 * k)) & 0xf]);
  }
  return t;
}

std::string read_token_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot read the token file");
  std::string line;
  std::getline(in, line);
  const auto b = line.find_first_not_of(" \t\r\n");
  const auto e = line.find_last_not_of(" \t\r\n");
  line = b == std::string::npos ? "" : line.substr(b, e - b + 1);
  if (line.size() < 16)
    throw std::runtime_error(path.string() +
                             ": the token on its first line must have at least 16 characters");
  // A guessable token is refused: the empirical entropy of its characters
  // (Shannon, bits per character, times its length) must reach 64 bits, as
  // 16 random hex digits do; a generated token has 128.
  std::map<char, int> count;
  for (const char c : line) ++count[c];
  double bits = 0;
  for (const auto& [c, n] : count) {
    const double p = static_cast<double>(n) / static_cast<double>(line.size());
    bits -= static_cast<double>(n) * std::log2(p);
  }
  if (bits < 64)
    throw std::runtime_error(path.string() + ": the token is too easy to guess (" +
                             std::to_string(static_cast<int>(bits)) +
                             " bits; at least 64: use 32 random hex digits, as `openssl rand -hex "
                             "16` prints)");
  return line;
}

bool tokens_equal(std::string_view a, std::string_view b) {
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  for (std::size_t i = 0; i < a.size(); ++i)
    diff |= static_cast<unsigned>(static_cast<unsigned char>(a[i]) ^
                                  static_cast<unsigned char>(i < b.size() ? b[i] : 0));
  return diff == 0;
}

}  // namespace mimu::hub
