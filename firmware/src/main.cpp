// The node firmware: the recorded sequence (sequence.hpp) through every
// filter of NodeFilters (filters.hpp), the same header-only code the host
// runs. Per filter it
//   1. times the updates alone (CMSDK timer read before and after the whole
//      block, so the count is exact: 40 instructions per tick under
//      -icount shift=0), and the same loop without the update (the cost of
//      building the samples, subtracted);
//   2. runs again, packs every output into a daisy-chain frame and prints it
//      hex-encoded, with the largest single update (timer read around each;
//      +-1 tick).
// Output lines (parsed by tests/firmware_test.cpp):
//   CAL instr=<n> timer0=<ticks> systick=<ticks>
//   SEQ <n> <description>
//   F <filter> <60 hex digits>                     one per sample
//   P gate n=<n> ticks=<ticks>                     input gate alone
//   R <filter> n=<n> update=<ticks> base=<ticks> max=<ticks> pack=<ticks> state=<bytes>
//   STACK used=<bytes> size=<bytes>
//   END
#include <cstddef>
#include <cstdint>

#include "board.hpp"
#include "mimu/proto/daisy_chain.hpp"
#include "mimu_fw/filters.hpp"
#include "mimu_fw/sequence.hpp"
#include "semihosting.hpp"
#include "startup.hpp"

namespace {

using mimu::fw::semihost::Console;
namespace board = mimu::fw::board;

constexpr std::uint8_t kNodeId = 1;

/// Keeps a value alive for the optimiser without costing a store to memory.
template <typename V>
void keep(const V& v) {
  asm volatile("" : : "r"(&v) : "memory");
}

/// Timer and SysTick over a loop of exactly 1 + 2 n instructions.
void calibrate(Console& out) {
  constexpr std::uint32_t kLoops = 100000;
  board::timer0::start();
  board::systick::start();
  // Let SysTick load its reload value before the first read.
  for (int i = 0; i < 100; ++i) asm volatile("");
  const std::uint32_t t0 = board::timer0::ticks();
  const std::uint32_t s0 = board::systick::value();
  std::uint32_t n = kLoops;
  asm volatile(
      "1:\n\t"
      "subs %0, %0, #1\n\t"
      "bne 1b\n\t"
      : "+r"(n)
      :
      : "cc");
  const std::uint32_t s1 = board::systick::value();
  const std::uint32_t t1 = board::timer0::ticks();
  out.put("CAL instr=")
      .dec(2 * kLoops)
      .put(" timer0=")
      .dec(t1 - t0)
      .put(" systick=")
      .dec(board::systick::elapsed(s0, s1));
  out.put('\n');
}

template <typename F>
void run_filter(Console& out) {
  const std::size_t n = mimu::fw::kSequenceLength;
  std::uint32_t update_ticks = 0, base_ticks = 0, max_ticks = 0, pack_ticks = 0;
  {
    F f;
    const std::uint32_t t0 = board::timer0::ticks();
    for (std::size_t i = 0; i < n; ++i) f.update(mimu::fw::to_imu_sample(mimu::fw::kSequence[i]));
    update_ticks = board::timer0::ticks() - t0;
    keep(f);
  }
  {
    const std::uint32_t t0 = board::timer0::ticks();
    for (std::size_t i = 0; i < n; ++i) {
      const auto s = mimu::fw::to_imu_sample(mimu::fw::kSequence[i]);
      keep(s);
    }
    base_ticks = board::timer0::ticks() - t0;
  }
  F f;
  std::uint8_t bytes[mimu::proto::kQuaternionFrameSize];
  for (std::size_t i = 0; i < n; ++i) {
    const auto s = mimu::fw::to_imu_sample(mimu::fw::kSequence[i]);
    const std::uint32_t t0 = board::timer0::ticks();
    f.update(s);
    const std::uint32_t t1 = board::timer0::ticks();
    if (t1 - t0 > max_ticks) max_ticks = t1 - t0;

    mimu::proto::Frame frame;
    frame.node_id = kNodeId;
    frame.counter = static_cast<std::uint16_t>(i);
    frame.flags = static_cast<std::uint16_t>(f.flags());
    frame.timestamp_us = static_cast<std::uint32_t>(s.t_ns / 1000);
    const auto q = f.quaternion();
    for (int k = 0; k < 4; ++k) frame.quat[k] = q[k];
    const std::uint32_t p0 = board::timer0::ticks();
    mimu::proto::pack(frame, bytes);
    pack_ticks += board::timer0::ticks() - p0;

    out.put("F ").put(f.name()).put(' ');
    for (const std::uint8_t b : bytes) out.hex(b, 2);
    out.put('\n');
  }
  out.put("R ").put(f.name()).put(" n=").dec(n).put(" update=").dec(update_ticks);
  out.put(" base=").dec(base_ticks).put(" max=").dec(max_ticks).put(" pack=").dec(pack_ticks);
  out.put(" state=").dec(sizeof(F)).put('\n');
}

/// Profile of one shared part: the input gate every filter runs first (its
/// timestamp-to-dt conversion is done in double, in software on this FPU).
void profile_gate(Console& out) {
  const std::size_t n = mimu::fw::kSequenceLength;
  mimu::fusion::InputGate<float> gate;
  const std::uint32_t t0 = board::timer0::ticks();
  for (std::size_t i = 0; i < n; ++i) {
    const auto r = gate.check(mimu::fw::to_imu_sample(mimu::fw::kSequence[i]));
    keep(r);
  }
  const std::uint32_t ticks = board::timer0::ticks() - t0;
  out.put("P gate n=").dec(n).put(" ticks=").dec(ticks).put('\n');
}

template <typename... Filters>
void run_all(Console& out, mimu::fw::FilterList<Filters...>) {
  (run_filter<Filters>(out), ...);
}

}  // namespace

extern "C" int app_main() {
  Console out;
  calibrate(out);
  out.put("SEQ ").dec(mimu::fw::kSequenceLength).put(' ').put(mimu::fw::kSequenceDescription);
  out.put('\n');
  profile_gate(out);
  run_all(out, mimu::fw::NodeFilters{});
  out.put("STACK used=")
      .dec(mimu::fw::stack_high_water())
      .put(" size=")
      .dec(mimu::fw::stack_size());
  out.put('\n').put("END\n");
  return 0;
}
