// Smallest firmware: proves the toolchain, startup, FPU and semihosting
// output and exit status under QEMU. Exits with 0 only if a float
// computation gives the expected bits (so a disabled FPU or a wrong ABI
// cannot pass).
#include <cstdint>
#include <cstring>

#include "semihosting.hpp"

extern "C" int app_main() {
  volatile float a = 1.5f, b = 2.25f;
  const float c = a * b + a;  // 4.875 exactly
  std::uint32_t bits;
  std::memcpy(&bits, &c, sizeof bits);
  mimu::fw::semihost::Console out;
  out.put("hello from the node: 1.5 * 2.25 + 1.5 = 0x").hex(bits).put('\n');
  return bits == 0x409C0000u ? 0 : 1;
}
