// What the startup code tells the rest of the firmware.
#pragma once

#include <cstddef>

namespace mimu::fw {

/// Bytes reserved for the stack (linker script).
std::size_t stack_size();
/// Deepest stack use so far, in bytes, from the paint laid at reset.
std::size_t stack_high_water();

}  // namespace mimu::fw
