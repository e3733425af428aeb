#include "semihosting.hpp"

namespace mimu::fw::semihost {
namespace {

constexpr std::uint32_t kSysWrite0 = 0x04;
constexpr std::uint32_t kSysExitExtended = 0x20;
constexpr std::uint32_t kAdpStoppedApplicationExit = 0x20026;

std::uint32_t call(std::uint32_t op, const void* arg) {
  // Thumb semihosting trap: BKPT 0xAB with the operation in r0, the
  // argument in r1, the result in r0.
  register std::uint32_t r0 asm("r0") = op;
  register const void* r1 asm("r1") = arg;
  asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

}  // namespace

void write0(const char* s) {
  call(kSysWrite0, s);
}

void exit(int code) {
  // The extended form carries the status; plain SYS_EXIT on A32/T32 can only
  // say "success" or "failure".
  const std::uint32_t block[2] = {kAdpStoppedApplicationExit, static_cast<std::uint32_t>(code)};
  call(kSysExitExtended, block);
  for (;;) {
  }
}

Console& Console::put(char c) {
  if (n_ + 1 >= sizeof buf_) flush();
  buf_[n_++] = c;
  if (c == '\n') flush();
  return *this;
}

Console& Console::put(const char* s) {
  while (*s) put(*s++);
  return *this;
}

Console& Console::dec(std::uint32_t v) {
  char tmp[10];
  int n = 0;
  do {
    tmp[n++] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v != 0);
  while (n > 0) put(tmp[--n]);
  return *this;
}

Console& Console::hex(std::uint32_t v, int digits) {
  for (int i = digits - 1; i >= 0; --i) put("0123456789abcdef"[(v >> (4 * i)) & 0xF]);
  return *this;
}

void Console::flush() {
  if (n_ == 0) return;
  buf_[n_] = '\0';
  write0(buf_);
  n_ = 0;
}

}  // namespace mimu::fw::semihost
