# Hand-written firmware (header-only, firmware/include/smartbeam/) and the generated headers of the built-in
# case (firmware/generated/, written by the Python generator; see GENERATED_HEADERS.md).
#
# Targets:
#   smartbeam_firmware   INTERFACE library: include paths + Eigen (the pybind11 module links it)
#   smartbeam-loop       native closed-loop executable         } only when the generated headers exist
#   smartbeam-bench-loop timing program (built, not run by ctest) }
#   test_* (ctest)       unit tests on hand-written fixtures (always), plus built-in checks when generated
set(SMARTBEAM_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/generated" CACHE PATH
    "Directory of the generated C headers (smartbeam_plant.h, smartbeam_<id>.h)")

add_library(smartbeam_firmware INTERFACE)
target_include_directories(smartbeam_firmware INTERFACE
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${SMARTBEAM_GENERATED_DIR})
target_link_libraries(smartbeam_firmware INTERFACE Eigen3::Eigen)
target_compile_features(smartbeam_firmware INTERFACE cxx_std_17)

set(SMARTBEAM_HAVE_GENERATED OFF)
if(EXISTS "${SMARTBEAM_GENERATED_DIR}/smartbeam_plant.h")
  set(SMARTBEAM_HAVE_GENERATED ON)
endif()
# Re-run the configure step when the generator lands (or removes) the plant header.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${SMARTBEAM_GENERATED_DIR}")
message(STATUS "smartbeam firmware: generated headers in ${SMARTBEAM_GENERATED_DIR}: ${SMARTBEAM_HAVE_GENERATED}")

# Our own programs: warnings as errors, Release at -O2 (portable: no -march), and never -ffast-math (the fault
# checks need IEEE NaN/inf; controller.hpp refuses to compile under it).
set(SMARTBEAM_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
function(smartbeam_program target)
  target_link_libraries(${target} PRIVATE smartbeam_firmware)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE ${SMARTBEAM_WARNINGS} -Werror $<$<CONFIG:Release>:-O2>)
  endif()
  if(SMARTBEAM_HAVE_GENERATED)
    target_compile_definitions(${target} PRIVATE SMARTBEAM_HAVE_GENERATED=1)
  endif()
endfunction()

if(SMARTBEAM_HAVE_GENERATED)
  add_executable(smartbeam-loop src/smartbeam_loop.cpp)
  smartbeam_program(smartbeam-loop)
  if(NOT SKBUILD)  # the wheel needs the executable only
    add_executable(smartbeam-bench-loop src/bench_loop.cpp)
    smartbeam_program(smartbeam-bench-loop)
  endif()
  if(SKBUILD)
    # pip puts it on PATH beside the `smartbeam` console script.
    install(TARGETS smartbeam-loop DESTINATION ${SKBUILD_SCRIPTS_DIR})
  endif()
endif()

if(SMARTBEAM_BUILD_TESTS)
  # enable_testing() is called by the top-level CMakeLists.txt, which ctest --test-dir <build> reads.
  add_subdirectory(tests)
endif()
