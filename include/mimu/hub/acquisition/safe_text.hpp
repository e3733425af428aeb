// Client-supplied text made safe to quote in a reply or a log: valid UTF-8,
// bounded in length. Used by every layer of the hub that echoes a name it
// was given (plugin names, stream names, requests), so that a JSON encoder
// never meets invalid UTF-8 and throws.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace mimu::hub {

/// At most `max_bytes` of `s` as valid UTF-8: cut at a character boundary,
/// each byte that is not part of a well-formed sequence replaced by '?'.
/// Every piece of client input quoted in a reply goes through this, so that
/// the JSON encoder never meets invalid UTF-8.
std::string safe_text(std::string_view s, std::size_t max_bytes);

}  // namespace mimu::hub
