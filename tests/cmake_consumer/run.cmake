# ctest driver of the consumer project: cmake -DMODE=package|subdirectory -DSOURCE=<smartbeam source>
#   -DBUILD=<smartbeam build tree> -DWORK=<scratch folder> -DGENERATOR=... -DVERSION=<smartbeam's version>
#   -DC_COMPILER=... -DCXX_COMPILER=...
#   -P run.cmake
# package: `cmake --install BUILD --prefix WORK/prefix`, then the consumer with find_package against that prefix
# only (no package registry, no source tree); subdirectory: the consumer with add_subdirectory(SOURCE).
# The user's header set is a copy of the built-in one in WORK/user-headers (as `smartbeam codegen --out` writes).
cmake_minimum_required(VERSION 3.21)
foreach(v MODE SOURCE BUILD WORK GENERATOR VERSION)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "run.cmake: -D${v}=... is required")
  endif()
endforeach()

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " shown "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${shown}")
  endif()
endfunction()

file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}/user-headers")
file(GLOB headers "${SOURCE}/firmware/generated/*.h")
file(COPY ${headers} DESTINATION "${WORK}/user-headers")

set(args -S "${SOURCE}/tests/cmake_consumer" -B "${WORK}/build" -G "${GENERATOR}"
         -DSMARTBEAM_CONSUMER_MODE=${MODE} "-DUSER_HEADER_SET=${WORK}/user-headers"
         -DCMAKE_FIND_PACKAGE_NO_PACKAGE_REGISTRY=ON -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF)
if(C_COMPILER)
  list(APPEND args "-DCMAKE_C_COMPILER=${C_COMPILER}" "-DCMAKE_CXX_COMPILER=${CXX_COMPILER}")
endif()
if(MODE STREQUAL "package")
  run(${CMAKE_COMMAND} --install "${BUILD}" --prefix "${WORK}/prefix")
  foreach(f include/smartbeam/controller.hpp include/smartbeam/generated/smartbeam_plant.h
            share/cmake/smartbeam/smartbeamConfig.cmake share/cmake/smartbeam/smartbeamConfigVersion.cmake
            share/cmake/smartbeam/smartbeamTargets.cmake)
    if(NOT EXISTS "${WORK}/prefix/${f}")
      message(FATAL_ERROR "cmake --install did not install ${f}")
    endif()
  endforeach()
  list(APPEND args "-DCMAKE_PREFIX_PATH=${WORK}/prefix" "-DSMARTBEAM_EXPECTED_PREFIX=${WORK}/prefix"
                   "-DSMARTBEAM_EXPECTED_VERSION=${VERSION}")
else()
  list(APPEND args "-DSMARTBEAM_SOURCE_DIR=${SOURCE}")
endif()
run(${CMAKE_COMMAND} ${args})
# Only the consumer's own programs: under add_subdirectory smartbeam's executables are in "all" too.
run(${CMAKE_COMMAND} --build "${WORK}/build" -j 2 --target consumer_builtin consumer_user consumer_c)
foreach(exe consumer_builtin consumer_user consumer_c)
  run("${WORK}/build/${exe}")
endforeach()
