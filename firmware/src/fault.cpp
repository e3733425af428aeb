// Firmware that faults on purpose (an undefined instruction, a UsageFault):
// the test checks that QEMU exits with the fault status (106), not 0 and
// not a hang.
#include "semihosting.hpp"

extern "C" int app_main() {
  mimu::fw::semihost::write0("about to execute an undefined instruction\n");
  asm volatile("udf #0");
  return 0;
}
