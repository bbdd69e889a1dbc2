# Hand-written firmware (header-only, firmware/include/smartbeam/) and the generated headers of the built-in
# case (firmware/generated/, written by the Python generator; see GENERATED_HEADERS.md).
#
# Targets:
#   smartbeam::firmware  (smartbeam_firmware)  INTERFACE: the hand-written headers + Eigen, C++17
#   smartbeam::generated (smartbeam_generated) INTERFACE: the generated headers of the built-in case (C99,
#                        no Eigen: a C-only project links this one alone)
#   smartbeam::firmware_mcu (smartbeam_firmware_mcu) INTERFACE: smartbeam::firmware with the settings a
#                        microcontroller build must have (cmake/smartbeamMcu.cmake: -DNDEBUG, -fno-exceptions,
#                        -fno-rtti, -ffp-contract=off, the MCU's evaluation order, -Wdouble-promotion); link this
#                        one from a firmware project, with the part's own -mcpu/-mfpu/-mfloat-abi in its toolchain
#   smartbeam_add_header_set(<name> DIRECTORY <dir>)  a user's own generated set (cmake/smartbeamFunctions.cmake)
#   smartbeam-loop       native closed-loop executable         } only when the generated headers exist and
#   smartbeam-bench-loop timing program (built, not run by ctest) } smartbeam is the top-level project, not
#                                                                   cross-compiling (a parent's firmware build
#                                                                   gets the firmware targets only)
#   test_* (ctest)       unit tests on hand-written fixtures (always), plus built-in checks when generated
include(GNUInstallDirs)
set(SMARTBEAM_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/generated" CACHE PATH
    "Directory of the generated C headers (smartbeam_plant.h, smartbeam_<id>.h)")

add_library(smartbeam_firmware INTERFACE)
add_library(smartbeam::firmware ALIAS smartbeam_firmware)
set_target_properties(smartbeam_firmware PROPERTIES EXPORT_NAME firmware)
target_include_directories(smartbeam_firmware INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(smartbeam_firmware INTERFACE Eigen3::Eigen)
target_compile_features(smartbeam_firmware INTERFACE cxx_std_17)

include("${PROJECT_SOURCE_DIR}/cmake/smartbeamMcu.cmake")
add_library(smartbeam_firmware_mcu INTERFACE)
add_library(smartbeam::firmware_mcu ALIAS smartbeam_firmware_mcu)
set_target_properties(smartbeam_firmware_mcu PROPERTIES EXPORT_NAME firmware_mcu)
target_link_libraries(smartbeam_firmware_mcu INTERFACE smartbeam_firmware)
target_compile_definitions(smartbeam_firmware_mcu INTERFACE ${SMARTBEAM_MCU_DEFINITIONS})
target_compile_options(smartbeam_firmware_mcu INTERFACE ${SMARTBEAM_MCU_OPTIONS})

# The built-in case's header set; installed under include/smartbeam/generated so that its plain names
# (smartbeam_plant.h) do not land in a shared include/ folder.
add_library(smartbeam_generated INTERFACE)
add_library(smartbeam::generated ALIAS smartbeam_generated)
set_target_properties(smartbeam_generated PROPERTIES EXPORT_NAME generated)
target_include_directories(smartbeam_generated INTERFACE
  $<BUILD_INTERFACE:${SMARTBEAM_GENERATED_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/smartbeam/generated>)

set(SMARTBEAM_HAVE_GENERATED OFF)
if(EXISTS "${SMARTBEAM_GENERATED_DIR}/smartbeam_plant.h")
  set(SMARTBEAM_HAVE_GENERATED ON)
  # Each member against the sha256 its set header pins (an edited header stops the configure).
  include("${PROJECT_SOURCE_DIR}/cmake/smartbeamFunctions.cmake")
  smartbeam_check_header_set("${SMARTBEAM_GENERATED_DIR}")
endif()
# Re-run the configure step when the generator lands (or removes) the plant header.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${SMARTBEAM_GENERATED_DIR}")
message(STATUS "smartbeam firmware: generated headers in ${SMARTBEAM_GENERATED_DIR}: ${SMARTBEAM_HAVE_GENERATED}")

# Our own programs: warnings as errors, Release at -O2 (portable: no -march), and never -ffast-math (the fault
# checks need IEEE NaN/inf; controller.hpp refuses to compile under it).
set(SMARTBEAM_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
function(smartbeam_program target)
  target_link_libraries(${target} PRIVATE smartbeam_firmware smartbeam_generated)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE ${SMARTBEAM_WARNINGS} -Werror $<$<CONFIG:Release>:-O2>)
  endif()
  if(SMARTBEAM_HAVE_GENERATED)
    target_compile_definitions(${target} PRIVATE SMARTBEAM_HAVE_GENERATED=1)
  endif()
endfunction()

# The host programs: only for smartbeam's own build (a parent that adds us, above all a cross-compiling firmware
# build, must not get a desktop executable in its default target).
if(SMARTBEAM_HAVE_GENERATED AND PROJECT_IS_TOP_LEVEL AND NOT CMAKE_CROSSCOMPILING)
  add_executable(smartbeam-loop src/smartbeam_loop.cpp)
  smartbeam_program(smartbeam-loop)
  target_compile_definitions(smartbeam-loop PRIVATE SMARTBEAM_LOOP_VERSION="${smartbeam_VERSION}")
  if(NOT SKBUILD)  # the wheel needs the executable only
    add_executable(smartbeam-bench-loop src/bench_loop.cpp)
    smartbeam_program(smartbeam-bench-loop)
  endif()
  if(SKBUILD)
    # pip puts it on PATH beside the `smartbeam` console script.
    install(TARGETS smartbeam-loop DESTINATION ${SKBUILD_SCRIPTS_DIR})
  elseif(SMARTBEAM_INSTALL)
    install(TARGETS smartbeam-loop RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endif()

if(SMARTBEAM_BUILD_TESTS)
  # enable_testing() is called by the top-level CMakeLists.txt, which ctest --test-dir <build> reads.
  add_subdirectory(tests)
endif()
