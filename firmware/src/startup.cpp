// Reset and fault handling for the Cortex-M4F node: vector table, FPU
// enable, .data/.bss set-up, stack painting, static constructors, app_main, and
// every fault turned into a non-zero emulator exit (semihosting) so that a
// crash fails the test instead of hanging it.
#include <array>
#include <cstddef>
#include <cstdint>
#include <new>

#include "board.hpp"
#include "semihosting.hpp"
#include "startup.hpp"

extern "C" {
// Linker script symbols (mps2-an386.ld).
extern std::uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end;
extern std::uint32_t __stack_bottom, __stack_top;
extern void (*__preinit_array_start[])();
extern void (*__preinit_array_end[])();
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();

// The application's entry (C++ forbids calling main itself).
int app_main();
[[noreturn]] void Reset_Handler();
void Fault_Handler();
}

namespace mimu::fw {

constexpr std::uint32_t kStackPaint = 0x5AA5C33Cu;

std::size_t stack_size() {
  return static_cast<std::size_t>(reinterpret_cast<std::uintptr_t>(&__stack_top) -
                                  reinterpret_cast<std::uintptr_t>(&__stack_bottom));
}

std::size_t stack_high_water() {
  // The deepest word that no longer holds the paint is the high-water mark.
  const std::uint32_t* p = &__stack_bottom;
  while (p < &__stack_top && *p == kStackPaint) ++p;
  return static_cast<std::size_t>(reinterpret_cast<std::uintptr_t>(&__stack_top) -
                                  reinterpret_cast<std::uintptr_t>(p));
}

namespace {

[[noreturn]] __attribute__((noinline)) void start_c() {
  // From here on floating-point instructions are allowed.
  std::uint32_t* src = &__data_load;
  for (std::uint32_t* dst = &__data_start; dst < &__data_end;) *dst++ = *src++;
  for (std::uint32_t* dst = &__bss_start; dst < &__bss_end;) *dst++ = 0;
  // Paint the stack below the current frame (the 256 bytes under sp are
  // left alone: this function's own frame lives there).
  std::uint32_t* sp;
  asm volatile("mov %0, sp" : "=r"(sp));
  for (std::uint32_t* p = &__stack_bottom; p < sp - 64; ++p) *p = kStackPaint;
  for (auto f = __preinit_array_start; f < __preinit_array_end; ++f) (*f)();
  for (auto f = __init_array_start; f < __init_array_end; ++f) (*f)();
  semihost::exit(app_main());
}

}  // namespace
}  // namespace mimu::fw

extern "C" {

void Reset_Handler() {
  // CPACR (0xE000ED88): full access to CP10 and CP11, the FPU. Until this
  // is done any floating-point instruction is a UsageFault (NOCP).
  mimu::fw::board::reg(0xE000ED88) |= 0xFu << 20;
  asm volatile("dsb\n\tisb" ::: "memory");
  // SHCSR: report MemManage, BusFault and UsageFault as themselves rather
  // than escalating to HardFault; CCR: trap integer division by zero.
  mimu::fw::board::reg(0xE000ED24) |= 0x7u << 16;
  mimu::fw::board::reg(0xE000ED14) |= 1u << 4;
  mimu::fw::start_c();
}

/// Prints what faulted and exits with 100 + the exception number
/// (HardFault 103, MemManage 104, BusFault 105, UsageFault 106).
[[noreturn]] void mimu_fault_report(const std::uint32_t* frame) {
  std::uint32_t ipsr;
  asm volatile("mrs %0, ipsr" : "=r"(ipsr));
  const std::uint32_t exc = ipsr & 0x1FF;
  mimu::fw::semihost::Console out;
  out.put("FAULT exception=").dec(exc);
  out.put(" pc=0x").hex(frame[6]).put(" lr=0x").hex(frame[5]);
  out.put(" cfsr=0x").hex(mimu::fw::board::reg(0xE000ED28));
  out.put(" hfsr=0x").hex(mimu::fw::board::reg(0xE000ED2C)).put('\n');
  mimu::fw::semihost::exit(static_cast<int>(100 + exc));
}

/// Every exception but reset lands here: pass the stacked frame (MSP or
/// PSP, by EXC_RETURN bit 2) to the report.
__attribute__((naked)) void Fault_Handler() {
  asm volatile(
      "tst lr, #4\n\t"
      "ite eq\n\t"
      "mrseq r0, msp\n\t"
      "mrsne r0, psp\n\t"
      "b mimu_fault_report\n\t");
}

// Called by a pure virtual call and by a failed assert: both are bugs, so
// they end the run with a status of their own instead of pulling in
// newlib's stdio-based reporting.
void __cxa_pure_virtual() {
  mimu::fw::semihost::write0("FAULT pure virtual call\n");
  mimu::fw::semihost::exit(98);
}
void __assert_func(const char* file, int line, const char*, const char* expr) {
  mimu::fw::semihost::Console out;
  out.put("FAULT assert ")
      .put(expr)
      .put(" at ")
      .put(file)
      .put(':')
      .dec(static_cast<std::uint32_t>(line));
  out.put('\n');
  mimu::fw::semihost::exit(97);
}

using Handler = void (*)();
struct VectorTable {
  const void* initial_sp;
  Handler system[15];           // reset and the 14 system exceptions
  std::array<Handler, 32> irq;  // the board's interrupts: none enabled
};

constexpr std::array<Handler, 32> all_faults() {
  std::array<Handler, 32> a{};
  for (auto& h : a) h = Fault_Handler;
  return a;
}

// Every exception but reset is a fault here: nothing is meant to interrupt.
__attribute__((section(".isr_vector"), used)) const VectorTable kVectorTable = {
    &__stack_top,
    {
        Reset_Handler,
        Fault_Handler,  // NMI
        Fault_Handler,  // HardFault
        Fault_Handler,  // MemManage
        Fault_Handler,  // BusFault
        Fault_Handler,  // UsageFault
        nullptr, nullptr, nullptr, nullptr,
        Fault_Handler,  // SVCall
        Fault_Handler,  // DebugMonitor
        nullptr,
        Fault_Handler,  // PendSV
        Fault_Handler,  // SysTick (its interrupt is never enabled)
    },
    all_faults(),
};

}  // extern "C"

// The filters are never deleted through a base pointer, but their virtual
// destructors make the compiler reference operator delete (the aligned
// forms: Eigen members make the filters over-aligned); defining them here
// keeps libstdc++'s, and with them free and malloc, out of the link.
namespace {
[[noreturn]] void deleted() {
  mimu::fw::semihost::write0("FAULT operator delete\n");
  mimu::fw::semihost::exit(96);
}
}  // namespace
void operator delete(void*) noexcept {
  deleted();
}
void operator delete(void*, std::size_t) noexcept {
  deleted();
}
void operator delete(void*, std::align_val_t) noexcept {
  deleted();
}
void operator delete(void*, std::size_t, std::align_val_t) noexcept {
  deleted();
}
