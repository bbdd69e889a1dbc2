# The compile settings of the firmware on a microcontroller, in one place: smartbeam::firmware_mcu carries them
# (firmware/CMakeLists.txt) and the PIL build (firmware/mcu/CMakeLists.txt) uses the same lists.
#   -DNDEBUG             Eigen's asserts off: with them, -Os/-O0 links __assert_func, stdio, _malloc_r and _sbrk
#                        (a heap) into the image (11.7 KB instead of 4.3 KB)
#   -fno-exceptions -fno-rtti  (C++) nothing of the unwinder or type info
#   -ffp-contract=off    no FMA the source does not write (GCC's default on the M4 fuses a * b + c where it likes:
#                        the bits would then depend on the optimiser; the controller fuses its own, SMARTBEAM_FMA)
#   SMARTBEAM_EXACT_ORDER=1  the MCU's evaluation order (arithmetic.hpp), bit-identical with the PIL's host build
#   -Wdouble-promotion   (the float settings) a warning for every float silently promoted to double: on a
#                        single-precision FPU that is a soft-double library call
# Never -ffast-math, -ffinite-math-only or -Ofast: types.hpp refuses to compile under them.
set(SMARTBEAM_MCU_DEFINITIONS NDEBUG SMARTBEAM_EXACT_ORDER=1)
set(SMARTBEAM_MCU_OPTIONS -ffp-contract=off -Wdouble-promotion $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti>)
