# Cross toolchain for the node firmware: Debian's gcc-arm-none-eabi with
# newlib, Cortex-M4F (the nRF52832's core; QEMU's mps2-an386 board runs it).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

find_program(MIMU_ARM_GCC arm-none-eabi-gcc REQUIRED)
find_program(MIMU_ARM_GXX arm-none-eabi-g++ REQUIRED)
find_program(MIMU_ARM_SIZE arm-none-eabi-size REQUIRED)
set(CMAKE_C_COMPILER ${MIMU_ARM_GCC})
set(CMAKE_CXX_COMPILER ${MIMU_ARM_GXX})
set(CMAKE_ASM_COMPILER ${MIMU_ARM_GCC})

# try_compile cannot link a bare-metal executable without our startup file.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(MIMU_CPU_FLAGS "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard")
set(CMAKE_C_FLAGS_INIT "${MIMU_CPU_FLAGS}")
set(CMAKE_CXX_FLAGS_INIT "${MIMU_CPU_FLAGS}")
set(CMAKE_ASM_FLAGS_INIT "${MIMU_CPU_FLAGS}")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
