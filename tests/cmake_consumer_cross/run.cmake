# ctest driver: cmake -DSOURCE=<smartbeam source> -DWORK=<scratch> -DGENERATOR=... -P run.cmake
# Configures tests/cmake_consumer_cross with firmware/mcu/arm-none-eabi-cortex-m4f.cmake and builds its default
# target ("all"): it must build, and only the firmware.
cmake_minimum_required(VERSION 3.21)
foreach(v SOURCE WORK GENERATOR)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "run.cmake: -D${v}=... is required")
  endif()
endforeach()
file(REMOVE_RECURSE "${WORK}")
execute_process(COMMAND ${CMAKE_COMMAND} -S "${SOURCE}/tests/cmake_consumer_cross" -B "${WORK}" -G "${GENERATOR}"
                        "-DSMARTBEAM_SOURCE_DIR=${SOURCE}" -DCMAKE_BUILD_TYPE=MinSizeRel
                        "-DCMAKE_TOOLCHAIN_FILE=${SOURCE}/firmware/mcu/arm-none-eabi-cortex-m4f.cmake"
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the cross consumer did not configure (${rc})")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build "${WORK}" -j 2 RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the cross consumer's default target did not build (${rc})")
endif()
file(GLOB_RECURSE exes "${WORK}/smartbeam/*smartbeam-loop*" "${WORK}/smartbeam/*bench-loop*")
if(exes)
  message(FATAL_ERROR "host programs were built: ${exes}")
endif()
