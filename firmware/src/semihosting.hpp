// ARM semihosting (the debugger/emulator interface QEMU implements with
// -semihosting-config enable=on): console output and exit with a status.
// Only the two calls the firmware needs, so no newlib stdio (which would
// allocate its buffers on the heap) is linked.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mimu::fw::semihost {

/// Writes a NUL-terminated string to the host's console (SYS_WRITE0).
void write0(const char* s);

/// Ends the emulation with `code` as QEMU's exit status (SYS_EXIT_EXTENDED).
[[noreturn]] void exit(int code);

/// Buffered line output: one semihosting call per line, not per character.
class Console {
 public:
  Console& put(char c);
  Console& put(const char* s);
  Console& dec(std::uint32_t v);
  Console& hex(std::uint32_t v, int digits = 8);
  void flush();

 private:
  char buf_[256];
  std::size_t n_ = 0;
};

}  // namespace mimu::fw::semihost
