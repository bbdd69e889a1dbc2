cmake_minimum_required(VERSION 3.21)  # PROJECT_IS_TOP_LEVEL
project(smartbeam VERSION 0.4.0 LANGUAGES C CXX)

# One build for four consumers: the firmware library and native executable, the C++ tests (ctest), the
# pybind11 module that scikit-build-core packs into the wheel, and other CMake projects (find_package(smartbeam)
# after `cmake --install`, or add_subdirectory; targets smartbeam::firmware and smartbeam::generated).
# Directory-scoped (not cached): a parent project that adds us keeps its own language settings.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# The build type and the tests are ours to choose only when we are the top-level project; under a parent's
# add_subdirectory both stay the parent's (nothing is written into its cache).
if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(SMARTBEAM_BUILD_TESTS "Build the C++ tests (ctest)" ${PROJECT_IS_TOP_LEVEL})
set(_smartbeam_install_default ${PROJECT_IS_TOP_LEVEL})
if(SKBUILD)
  set(_smartbeam_install_default OFF)  # the wheel carries the Python module and smartbeam-loop only
endif()
option(SMARTBEAM_INSTALL "install() rules of the CMake package (headers, smartbeam-loop, config files)"
       ${_smartbeam_install_default})

# Eigen is headers only: its CMake package where there is one; under a cross-compiling parent (whose toolchain
# file confines find_package to the target's sysroot, where Eigen has no package) the build machine's headers.
find_package(Eigen3 3.3 NO_MODULE QUIET)
if(NOT TARGET Eigen3::Eigen)
  find_path(SMARTBEAM_EIGEN3_INCLUDE_DIR Eigen/Core PATHS /usr/include/eigen3 /usr/local/include/eigen3
            NO_CMAKE_FIND_ROOT_PATH)
  if(NOT SMARTBEAM_EIGEN3_INCLUDE_DIR)
    message(FATAL_ERROR "smartbeam: Eigen 3 not found (Debian: libeigen3-dev)")
  endif()
  add_library(Eigen3::Eigen INTERFACE IMPORTED)
  set_target_properties(Eigen3::Eigen PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${SMARTBEAM_EIGEN3_INCLUDE_DIR}")
endif()

if(SMARTBEAM_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(firmware)

if(NOT SKBUILD AND PROJECT_IS_TOP_LEVEL)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_Interpreter_FOUND)
    # The committed headers of the built-in case come from the generator, never from an editor:
    #   cmake --build <build> --target smartbeam_headers
    add_custom_target(smartbeam_headers
      COMMAND ${Python3_EXECUTABLE} tools/gen_headers.py
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
      COMMENT "smartbeam codegen -> firmware/generated/"
      VERBATIM)
    if(SMARTBEAM_BUILD_TESTS)
      add_test(NAME generated_headers_up_to_date
               COMMAND ${Python3_EXECUTABLE} tools/gen_headers.py --check
               WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
    endif()
  endif()
endif()

if(SKBUILD)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  # The bindings in a few files by what they bind (python/bindings/common.hpp says which).
  pybind11_add_module(_firmware MODULE python/bindings/module.cpp python/bindings/noise.cpp
                      python/bindings/controllers.cpp python/bindings/user.cpp python/bindings/builtin.cpp)
  target_link_libraries(_firmware PRIVATE smartbeam_firmware smartbeam_generated)
  # The bindings validate the firmware against the Python reference, the C step and the MCU: the MCU's
  # evaluation order (arithmetic.hpp), not the desktop's vectorised one.
  target_compile_definitions(_firmware PRIVATE SMARTBEAM_EXACT_ORDER=1)
  install(TARGETS _firmware DESTINATION smartbeam)
endif()

# find_package(smartbeam) support: install/export rules, config and version file, and the consumer tests.
include(cmake/smartbeamPackage.cmake)
