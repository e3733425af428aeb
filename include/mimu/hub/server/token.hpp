// The hub's access token: requests that change state or load code must carry
// it. Generated at start (128 random bits, printed) or read from a file.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace mimu::hub {

/// 32 hex digits from std::random_device.
std::string generate_token();
/// The first line of the file, trimmed; throws std::runtime_error naming the
/// file when it is missing, empty or shorter than 16 characters.
std::string read_token_file(const std::filesystem::path& path);
/// Compares in time independent of where the strings differ.
bool tokens_equal(std::string_view a, std::string_view b);

}  // namespace mimu::hub
