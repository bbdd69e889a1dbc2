# The CMake package of the firmware: install/export rules, smartbeamConfig.cmake and its version file, and
# the tests that a consumer project builds against it both ways (installed package, add_subdirectory).
# Included from the top-level CMakeLists.txt after the targets exist.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include("${CMAKE_CURRENT_LIST_DIR}/smartbeamFunctions.cmake")

# Header-only and free of the build machine's paths: the config goes under share/, architecture-independent.
set(SMARTBEAM_INSTALL_CMAKEDIR "${CMAKE_INSTALL_DATADIR}/cmake/smartbeam")

if(SMARTBEAM_INSTALL)
  install(TARGETS smartbeam_firmware smartbeam_firmware_mcu smartbeam_generated EXPORT smartbeamTargets)
  install(DIRECTORY "${PROJECT_SOURCE_DIR}/firmware/include/smartbeam"
          DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}" FILES_MATCHING PATTERN "*.hpp")
  install(DIRECTORY "${SMARTBEAM_GENERATED_DIR}/" DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/smartbeam/generated"
          FILES_MATCHING PATTERN "*.h")
  install(FILES "${PROJECT_SOURCE_DIR}/firmware/GENERATED_HEADERS.md" DESTINATION "${CMAKE_INSTALL_DOCDIR}")
  install(EXPORT smartbeamTargets NAMESPACE smartbeam:: DESTINATION "${SMARTBEAM_INSTALL_CMAKEDIR}")

  configure_package_config_file("${CMAKE_CURRENT_LIST_DIR}/smartbeamConfig.cmake.in"
    "${PROJECT_BINARY_DIR}/smartbeamConfig.cmake" INSTALL_DESTINATION "${SMARTBEAM_INSTALL_CMAKEDIR}")
  # 0.x: a minor version may change the header contract, so only the same minor version is compatible.
  write_basic_package_version_file("${PROJECT_BINARY_DIR}/smartbeamConfigVersion.cmake"
    VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES "${PROJECT_BINARY_DIR}/smartbeamConfig.cmake" "${PROJECT_BINARY_DIR}/smartbeamConfigVersion.cmake"
                "${CMAKE_CURRENT_LIST_DIR}/smartbeamFunctions.cmake"
          DESTINATION "${SMARTBEAM_INSTALL_CMAKEDIR}")
endif()

# A consumer project (tests/cmake_consumer) configured, built and run against this build: once against the
# package installed into a scratch prefix (find_package(smartbeam CONFIG REQUIRED)), once with
# add_subdirectory of this source tree.
if(SMARTBEAM_BUILD_TESTS AND SMARTBEAM_INSTALL AND NOT SKBUILD)
  foreach(mode package subdirectory)
    add_test(NAME cmake_consumer_${mode}
      COMMAND ${CMAKE_COMMAND} -DMODE=${mode} -DSOURCE=${PROJECT_SOURCE_DIR} -DBUILD=${PROJECT_BINARY_DIR}
              -DWORK=${PROJECT_BINARY_DIR}/cmake_consumer/${mode} -DGENERATOR=${CMAKE_GENERATOR}
              -DVERSION=${PROJECT_VERSION}
              -DC_COMPILER=${CMAKE_C_COMPILER} -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
              -P ${PROJECT_SOURCE_DIR}/tests/cmake_consumer/run.cmake)
    set_tests_properties(cmake_consumer_${mode} PROPERTIES TIMEOUT 300)
  endforeach()
endif()

# A cross-compiling parent (the Cortex-M4F toolchain file) that adds this source tree: its default target builds
# the firmware targets only (tests/cmake_consumer_cross). Only where the cross compiler is installed.
find_program(SMARTBEAM_ARM_GXX arm-none-eabi-g++)
if(SMARTBEAM_BUILD_TESTS AND SMARTBEAM_ARM_GXX AND NOT SKBUILD)
  add_test(NAME cmake_consumer_cross
    COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR} -DWORK=${PROJECT_BINARY_DIR}/cmake_consumer/cross
            -DGENERATOR=${CMAKE_GENERATOR} -P ${PROJECT_SOURCE_DIR}/tests/cmake_consumer_cross/run.cmake)
  set_tests_properties(cmake_consumer_cross PROPERTIES TIMEOUT 300)
endif()
