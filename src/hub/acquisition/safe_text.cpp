#include "mimu/hub/acquisition/safe_text.hpp"

#include <algorithm>

namespace mimu::hub {

std::string safe_text(std::string_view s, std::size_t max_bytes) {
  std::string out;
  out.reserve(std::min(s.size(), max_bytes));
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    // The length of a well-formed sequence starting here (RFC 3629, table 3-7
    // of the Unicode standard): 0 if the lead byte or a continuation is bad.
    std::size_t n = 0;
    if (c < 0x80)
      n = 1;
    else if (c >= 0xc2 && c <= 0xdf)
      n = 2;
    else if (c >= 0xe0 && c <= 0xef)
      n = 3;
    else if (c >= 0xf0 && c <= 0xf4)
      n = 4;
    if (n > 1) {
      if (i + n > s.size()) {
        n = 0;
      } else {
        const auto c1 = static_cast<unsigned char>(s[i + 1]);
        unsigned lo = 0x80, hi = 0xbf;
        if (c == 0xe0) lo = 0xa0;
        if (c == 0xed) hi = 0x9f;  // no UTF-16 surrogates
        if (c == 0xf0) lo = 0x90;
        if (c == 0xf4) hi = 0x8f;  // nothing above U+10FFFF
        if (c1 < lo || c1 > hi) n = 0;
        for (std::size_t k = 2; n != 0 && k < n; ++k)
          if ((static_cast<unsigned char>(s[i + k]) & 0xc0) != 0x80) n = 0;
      }
    }
    const std::size_t take = n == 0 ? 1 : n;
    if (out.size() + take > max_bytes) break;
    if (n == 0)
      out.push_back('?');
    else
      out.append(s.substr(i, n));
    i += take;
  }
  return out;
}

}  // namespace mimu::hub
