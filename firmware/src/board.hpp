// The two timers of QEMU's mps2-an386 board the firmware reads. Both count
// the 25 MHz system clock; with -icount shift=0 QEMU advances virtual time by
// 1 ns per instruction, so one tick is exactly 40 instructions (main.cpp
// checks this on a loop of known length and prints the result).
#pragma once

#include <cstdint>

namespace mimu::fw::board {

inline volatile std::uint32_t& reg(std::uintptr_t addr) {
  return *reinterpret_cast<volatile std::uint32_t*>(addr);
}

/// CMSDK APB timer 0 (0x40000000): 32-bit down-counter at the APB clock.
namespace timer0 {
constexpr std::uintptr_t kBase = 0x40000000;
inline void start() {
  reg(kBase + 0x0) = 0;           // CTRL: stop
  reg(kBase + 0x8) = 0xFFFFFFFF;  // RELOAD
  reg(kBase + 0x4) = 0xFFFFFFFF;  // VALUE
  reg(kBase + 0x0) = 1;           // CTRL: enable
}
/// Ticks since start() (the counter runs down; wraps after 171 s).
inline std::uint32_t ticks() {
  return 0xFFFFFFFFu - reg(kBase + 0x4);
}
}  // namespace timer0

/// SysTick (0xE000E010) on the processor clock: 24-bit down-counter.
namespace systick {
inline void start() {
  reg(0xE000E014) = 0x00FFFFFF;  // SYST_RVR
  reg(0xE000E018) = 0;           // SYST_CVR: any write clears it; reloads on the next tick
  reg(0xE000E010) = 0x5;         // SYST_CSR: CLKSOURCE = processor, ENABLE
}
inline std::uint32_t value() {
  return reg(0xE000E018);
}
/// Ticks from an earlier value() to a later one (modulo 2^24).
inline std::uint32_t elapsed(std::uint32_t from, std::uint32_t to) {
  return (from - to) & 0x00FFFFFFu;
}
}  // namespace systick

}  // namespace mimu::fw::board
