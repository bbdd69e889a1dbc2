# A stand-alone project that uses smartbeam as another project would (tests/cmake_consumer/run.cmake builds it):
#   -DSMARTBEAM_CONSUMER_MODE=package       find_package(smartbeam CONFIG REQUIRED) from an installed prefix
#   -DSMARTBEAM_CONSUMER_MODE=subdirectory  add_subdirectory(<smartbeam source>), -DSMARTBEAM_SOURCE_DIR=...
# and -DUSER_HEADER_SET=<dir>: a header set written by `smartbeam codegen --out <dir>` (the user's own).
cmake_minimum_required(VERSION 3.21)
project(smartbeam_consumer LANGUAGES C CXX)

if(SMARTBEAM_CONSUMER_MODE STREQUAL "package")
  # The version of the tree that installed it (run.cmake passes it): the version file must accept it.
  find_package(smartbeam ${SMARTBEAM_EXPECTED_VERSION} EXACT CONFIG REQUIRED)
  # The targets must come from the installed prefix, not from a source or build tree.
  get_target_property(inc smartbeam::firmware INTERFACE_INCLUDE_DIRECTORIES)
  foreach(d ${inc} ${smartbeam_DIR})
    if(NOT d MATCHES "^${SMARTBEAM_EXPECTED_PREFIX}/")
      message(FATAL_ERROR "smartbeam::firmware points outside the installed prefix: ${d}")
    endif()
  endforeach()
  message(STATUS "consumer: smartbeam ${smartbeam_VERSION} from ${smartbeam_DIR}")
elseif(SMARTBEAM_CONSUMER_MODE STREQUAL "subdirectory")
  # Configured without a build type (run.cmake): the case where a forced default used to leak into our cache.
  set(build_type_before "$CACHE{CMAKE_BUILD_TYPE}")
  add_subdirectory("${SMARTBEAM_SOURCE_DIR}" smartbeam)
  # As a sub-project smartbeam adds no tests and leaves the parent's build type alone.
  if(SMARTBEAM_BUILD_TESTS)
    message(FATAL_ERROR "smartbeam's tests default to ON under add_subdirectory")
  endif()
  if(NOT "$CACHE{CMAKE_BUILD_TYPE}" STREQUAL "${build_type_before}" OR NOT CMAKE_BUILD_TYPE STREQUAL "${build_type_before}")
    message(FATAL_ERROR "smartbeam changed the parent's CMAKE_BUILD_TYPE from '${build_type_before}' to "
                        "'${CMAKE_BUILD_TYPE}' (cache: '$CACHE{CMAKE_BUILD_TYPE}')")
  endif()
  if(TARGET test_controller)
    message(FATAL_ERROR "smartbeam's C++ tests were added to the parent project")
  endif()
else()
  message(FATAL_ERROR "SMARTBEAM_CONSUMER_MODE must be package or subdirectory, got '${SMARTBEAM_CONSUMER_MODE}'")
endif()

foreach(t smartbeam::firmware smartbeam::generated)
  if(NOT TARGET ${t})
    message(FATAL_ERROR "target ${t} is missing")
  endif()
endforeach()

# C++: the firmware on the built-in case's headers.
add_executable(consumer_builtin consumer_builtin.cpp)
target_link_libraries(consumer_builtin PRIVATE smartbeam::firmware smartbeam::generated)

# C++: the firmware on the user's own header set.
smartbeam_add_header_set(user_headers DIRECTORY "${USER_HEADER_SET}")
add_executable(consumer_user consumer_user.cpp)
target_link_libraries(consumer_user PRIVATE user_headers)

# C99 only: the headers without the firmware (no Eigen, no C++).
smartbeam_add_header_set(user_headers_c DIRECTORY "${USER_HEADER_SET}" C_ONLY)
add_executable(consumer_c consumer_c.c)
set_target_properties(consumer_c PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_link_libraries(consumer_c PRIVATE user_headers_c)
get_target_property(c_links user_headers_c INTERFACE_LINK_LIBRARIES)
if(c_links)
  message(FATAL_ERROR "the C_ONLY header set links ${c_links}")
endif()
