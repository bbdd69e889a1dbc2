# CMake toolchain file: arm-none-eabi GCC for a Cortex-M4F (STM32F4 class), hard float, single-precision FPU.
#   cmake -S firmware/mcu -B build/mcu/target -DCMAKE_TOOLCHAIN_FILE=firmware/mcu/arm-none-eabi-cortex-m4f.cmake
# Debian: gcc-arm-none-eabi, libnewlib-arm-none-eabi, libstdc++-arm-none-eabi-newlib.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_CXX_COMPILER arm-none-eabi-g++)
set(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
# No target libraries to run a test link against before the board's linker script is known.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# The part: Cortex-M4, Thumb-2, FPv4-SP (single precision only: double is software), hard-float ABI.
set(SMARTBEAM_MCU_CPU_FLAGS "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard")
# Embedded C++: no exceptions, no RTTI, no thread-safe static guards (__cxa_guard_* would pull the unwinder in).
set(CMAKE_C_FLAGS_INIT "${SMARTBEAM_MCU_CPU_FLAGS} -ffunction-sections -fdata-sections")
set(CMAKE_CXX_FLAGS_INIT
    "${SMARTBEAM_MCU_CPU_FLAGS} -ffunction-sections -fdata-sections -fno-exceptions -fno-rtti -fno-threadsafe-statics -fno-use-cxa-atexit")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${SMARTBEAM_MCU_CPU_FLAGS} -Wl,--gc-sections")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
