cmake_minimum_required(VERSION 3.18)
project(smartbeam VERSION 0.2.0 LANGUAGES C CXX)

# One build for three consumers: the firmware library and native executable, the C++ tests (ctest), and the
# pybind11 module that scikit-build-core packs into the wheel.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(SMARTBEAM_BUILD_TESTS "Build the C++ tests (ctest)" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

if(SMARTBEAM_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(firmware)

if(NOT SKBUILD)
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
  pybind11_add_module(_firmware MODULE python/bindings/firmware_module.cpp)
  target_link_libraries(_firmware PRIVATE smartbeam_firmware)
  install(TARGETS _firmware DESTINATION smartbeam)
endif()
