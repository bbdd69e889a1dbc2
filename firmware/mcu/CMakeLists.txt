# The firmware on a Cortex-M4F: the processor-in-the-loop application and the footprint probes for Arm's MPS2
# AN386 board (QEMU -machine mps2-an386), and the host build of the same PIL application for the comparison.
# tools/mcu-pil.sh configures it twice:
#   target: cmake -S firmware/mcu -B build/mcu/target -DCMAKE_TOOLCHAIN_FILE=firmware/mcu/arm-none-eabi-cortex-m4f.cmake
#   host:   cmake -S firmware/mcu -B build/mcu/host
#
# Both sides compile with -ffp-contract=off (GCC's default on the M4 would fuse a * b + c into VFMA wherever it
# likes, and x86 cannot do the same fusions) and SMARTBEAM_FMA=1 (the controller's own multiply-adds fused,
# explicitly, by std::fma: exact on both sides); the host with EIGEN_DONT_VECTORIZE (Eigen's SSE reductions
# would sum the plant's outputs in another order than the M4's scalar code). So every floating-point operation
# is the same IEEE operation on the same operands in the same order on both, and the records agree bit for bit.
cmake_minimum_required(VERSION 3.18)
project(smartbeam_mcu LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
set(CMAKE_C_FLAGS_RELEASE "-O2 -DNDEBUG")
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")

get_filename_component(SMARTBEAM_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(SMARTBEAM_GENERATED_DIR "${SMARTBEAM_ROOT}/firmware/generated" CACHE PATH "generated headers")
set(PIL_N_STEPS 4000 CACHE STRING "steps per closed loop in the PIL run (0.4 s at 10 kHz)")
set(PIL_PROFILE_STEPS 200 CACHE STRING "steps per controller in the traced profile run")
set(PIL_SEED 1 CACHE STRING "seed of the white-noise force")

# Eigen's headers only (no CMake package on the target): the host's copy serves both builds.
find_path(EIGEN3_INCLUDE_DIR Eigen/Core PATHS /usr/include/eigen3 /usr/local/include/eigen3
          NO_CMAKE_FIND_ROOT_PATH REQUIRED)
find_package(Python3 COMPONENTS Interpreter REQUIRED)

# The white-noise force of the PIL runs, written by the project's Python noise (bit-equal to noise.hpp).
set(PIL_FORCES_H "${CMAKE_CURRENT_BINARY_DIR}/pil_forces.h")
add_custom_command(OUTPUT ${PIL_FORCES_H}
  COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${SMARTBEAM_ROOT}/python
          ${Python3_EXECUTABLE} ${SMARTBEAM_ROOT}/tools/mcu_pil.py forces --steps ${PIL_N_STEPS} --seed ${PIL_SEED}
          --plant ${SMARTBEAM_GENERATED_DIR}/smartbeam_plant.h --out ${PIL_FORCES_H}
  DEPENDS ${SMARTBEAM_ROOT}/tools/mcu_pil.py ${SMARTBEAM_GENERATED_DIR}/smartbeam_plant.h
  COMMENT "PIL force table")
add_custom_target(pil_forces DEPENDS ${PIL_FORCES_H})

# The generated C step of every controller header (smartbeam codegen --c-step's text, for the committed headers'
# generation), for the PIL's C rows and the C link checks.
set(PIL_IDS lqg_x_initial lqg_x_white_noise lqg_y_initial lqg_y_white_noise cgvf_initial cgvf_white_noise
            cavf_initial cavf_white_noise)
set(PIL_CSTEP_DIR "${CMAKE_CURRENT_BINARY_DIR}/csteps")
set(PIL_CSTEP_HEADERS "")
set(PIL_CTRL_HEADERS "")
foreach(id ${PIL_IDS})
  list(APPEND PIL_CSTEP_HEADERS "${PIL_CSTEP_DIR}/smartbeam_${id}_step.h")
  list(APPEND PIL_CTRL_HEADERS "${SMARTBEAM_GENERATED_DIR}/smartbeam_${id}.h")
endforeach()
add_custom_command(OUTPUT ${PIL_CSTEP_HEADERS}
  COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${SMARTBEAM_ROOT}/python
          ${Python3_EXECUTABLE} ${SMARTBEAM_ROOT}/tools/mcu_pil.py csteps --generated ${SMARTBEAM_GENERATED_DIR}
          --out ${PIL_CSTEP_DIR}
  DEPENDS ${SMARTBEAM_ROOT}/tools/mcu_pil.py ${SMARTBEAM_ROOT}/python/smartbeam/codegen/cstep.py ${PIL_CTRL_HEADERS}
  COMMENT "PIL C step headers")
add_custom_target(pil_csteps DEPENDS ${PIL_CSTEP_HEADERS})

# The microcontroller settings of smartbeam::firmware_mcu (-DNDEBUG, -fno-exceptions, -fno-rtti, -ffp-contract=off,
# the MCU's evaluation order, -Wdouble-promotion): the same lists here.
include(${SMARTBEAM_ROOT}/cmake/smartbeamMcu.cmake)

set(PIL_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -Werror)
set(PIL_DEFS PIL_N_STEPS=${PIL_N_STEPS} PIL_PROFILE_STEPS=${PIL_PROFILE_STEPS} SMARTBEAM_FMA=1)
# -fno-ipa-icf: keep the per-header step functions apart (identical code would be folded into one symbol).
set(PIL_FLAGS -ffp-contract=off -fno-ipa-icf)

function(pil_common target)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}
                             ${SMARTBEAM_ROOT}/firmware/include ${SMARTBEAM_GENERATED_DIR})
  target_include_directories(${target} SYSTEM PRIVATE ${EIGEN3_INCLUDE_DIR})
  target_compile_options(${target} PRIVATE ${PIL_FLAGS} $<$<COMPILE_LANGUAGE:CXX>:${PIL_WARNINGS}>)
  target_compile_definitions(${target} PRIVATE ${PIL_DEFS})
  target_include_directories(${target} PRIVATE ${PIL_CSTEP_DIR})
  add_dependencies(${target} pil_forces pil_csteps)
endfunction()

if(CMAKE_CROSSCOMPILING)
  # ---------------------------------------------------------------------------------------------- target
  set(LD_SCRIPT ${CMAKE_CURRENT_SOURCE_DIR}/mps2_an386.ld)
  add_library(bsp OBJECT bsp.c)
  target_compile_options(bsp PRIVATE -Wall -Wextra -Werror)
  # Own start-up code (bsp.c), newlib-nano for memcpy/memset only, no semihosting library (bsp.c does it).
  set(MCU_LINK -T${LD_SCRIPT} -nostartfiles --specs=nano.specs --specs=nosys.specs -Wl,--cref)

  function(mcu_executable target)
    set_target_properties(${target} PROPERTIES SUFFIX ".elf" LINK_DEPENDS ${LD_SCRIPT})
    target_link_libraries(${target} PRIVATE bsp)
    target_link_options(${target} PRIVATE ${MCU_LINK} -Wl,-Map=$<TARGET_FILE_DIR:${target}>/${target}.map)
  endfunction()

  foreach(scalar float double)
    add_executable(pil_${scalar} pil.cpp pil_cstep.c)
    pil_common(pil_${scalar})
    target_compile_definitions(pil_${scalar} PRIVATE PIL_SCALAR=${scalar})
    if(scalar STREQUAL "float")
      target_compile_definitions(pil_${scalar} PRIVATE SB_STEP_FLOAT=1)
    endif()
    mcu_executable(pil_${scalar})
  endforeach()

  # Link checks (issue 16): float images of the C++ controller (smartbeam::firmware_mcu's settings) and of the
  # C step, at -Os and -O2, must link none of __assert_func, the allocator (_malloc_r, _sbrk), printf or a
  # soft-double routine (__aeabi_d*); check_link.cmake runs nm after the link and fails the build. The negative
  # control (-Os without NDEBUG) must link __assert_func: it proves the check sees what it looks for.
  set(LC_CHECK ${CMAKE_COMMAND} -DNM=${CMAKE_NM})
  set(LC_SCRIPT -P ${CMAKE_CURRENT_SOURCE_DIR}/check_link.cmake)
  foreach(opt Os O2)
    foreach(id lqg_x_initial cavf_white_noise)
      string(TOUPPER ${id} ID)
      add_executable(lc_cpp_${id}_${opt} footprint.cpp)
      add_executable(lc_c_${id}_${opt} linkcheck_c.c)
      foreach(t lc_cpp_${id}_${opt} lc_c_${id}_${opt})
        pil_common(${t})
        target_compile_definitions(${t} PRIVATE ${SMARTBEAM_MCU_DEFINITIONS} "FP_HEADER=\"smartbeam_${id}.h\""
                                   FP_P=SB_${ID} FP_p=sb_${id} FP_SCALAR=float SB_STEP_FLOAT=1
                                   "LC_STEP_HEADER=\"smartbeam_${id}_step.h\"" LC_p=sb_${id})
        target_compile_options(${t} PRIVATE ${SMARTBEAM_MCU_OPTIONS} -${opt})
        mcu_executable(${t})
        add_custom_command(TARGET ${t} POST_BUILD COMMAND ${LC_CHECK} -DELF=$<TARGET_FILE:${t}> ${LC_SCRIPT} VERBATIM)
      endforeach()
    endforeach()
  endforeach()
  # (An object archive, not an image: without NDEBUG the image does not even link here, __assert_func's printf
  # wanting _sbrk and a heap the linker script does not have; the archive's undefined __assert_func shows it.)
  add_library(lc_negative_control STATIC footprint.cpp)
  pil_common(lc_negative_control)
  target_compile_definitions(lc_negative_control PRIVATE "FP_HEADER=\"smartbeam_lqg_x_initial.h\""
                             FP_P=SB_LQG_X_INITIAL FP_p=sb_lqg_x_initial FP_SCALAR=float)
  target_compile_options(lc_negative_control PRIVATE -Os -UNDEBUG)
  add_custom_command(TARGET lc_negative_control POST_BUILD
                     COMMAND ${LC_CHECK} -DELF=$<TARGET_FILE:lc_negative_control> -DEXPECT=__assert_func ${LC_SCRIPT} VERBATIM)

  # Footprint probes: one per generated controller header and Scalar, and the empty program.
  file(GLOB CTRL_HEADERS "${SMARTBEAM_GENERATED_DIR}/smartbeam_*.h")
  add_executable(fp_empty footprint.cpp)
  pil_common(fp_empty)
  target_compile_definitions(fp_empty PRIVATE FP_EMPTY=1)
  mcu_executable(fp_empty)
  foreach(h ${CTRL_HEADERS})
    get_filename_component(name ${h} NAME_WE)
    string(REGEX REPLACE "^smartbeam_" "" id ${name})
    if(id STREQUAL "plant" OR id STREQUAL "generated")
      continue()
    endif()
    string(TOUPPER ${id} ID)
    foreach(scalar float double)
      add_executable(fp_${id}_${scalar} footprint.cpp)
      pil_common(fp_${id}_${scalar})
      target_compile_definitions(fp_${id}_${scalar} PRIVATE "FP_HEADER=\"${name}.h\"" FP_P=SB_${ID}
                                 FP_p=sb_${id} FP_SCALAR=${scalar})
      mcu_executable(fp_${id}_${scalar})
    endforeach()
  endforeach()
else()
  # ------------------------------------------------------------------------------------------------ host
  foreach(scalar float double)
    add_executable(pil_host_${scalar} pil.cpp pil_cstep.c bsp_host.c)
    pil_common(pil_host_${scalar})
    # The target's evaluation order and fusions on the host: SMARTBEAM_EXACT_ORDER (the default only on Arm) and
    # SB_STEP_FMA (the C step's fmaf, as SMARTBEAM_FMA=1 for the C++ one).
    target_compile_definitions(pil_host_${scalar} PRIVATE PIL_SCALAR=${scalar} EIGEN_DONT_VECTORIZE
                               SMARTBEAM_EXACT_ORDER=1 SB_STEP_FMA=1)
    if(scalar STREQUAL "float")
      target_compile_definitions(pil_host_${scalar} PRIVATE SB_STEP_FLOAT=1)
    endif()
    target_link_libraries(pil_host_${scalar} PRIVATE m)
  endforeach()
endif()
