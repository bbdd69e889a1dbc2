# C++ tests (ctest). The fixtures in fixtures/ are written by make_fixtures.py (committed; rerun it after
# changing it). Tests that need the built-in generated headers are added only when they exist.
set(FIXTURES ${CMAKE_CURRENT_SOURCE_DIR}/fixtures)

function(smartbeam_test name)
  cmake_parse_arguments(T "" "" "SOURCES;OPTIONS;LINK" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  smartbeam_program(${name})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${FIXTURES})
  # Tests keep their asserts whatever the build type (Eigen's malloc check is an assert).
  target_compile_options(${name} PRIVATE -UNDEBUG ${T_OPTIONS})
  target_link_options(${name} PRIVATE ${T_LINK})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 60)
endfunction()

smartbeam_test(test_controller SOURCES test_controller.cpp)
smartbeam_test(test_plant SOURCES test_plant.cpp)
smartbeam_test(test_noise SOURCES test_noise.cpp)
smartbeam_test(test_nomalloc SOURCES test_nomalloc.cpp)
add_test(NAME test_nomalloc_negative_control COMMAND test_nomalloc --negative-control)
set_tests_properties(test_nomalloc_negative_control PROPERTIES
  PASS_REGULAR_EXPRESSION "heap allocation is forbidden" TIMEOUT 60)

# The flag sets that delete the NaN checks are refused at compile time (types.hpp): each must fail to compile,
# with the guard's message (a plain compile of the same file passes: test_controller).
foreach(flag -ffast-math -ffinite-math-only)
  string(REPLACE "-" "_" tag "${flag}")
  add_test(NAME test_refuses${tag}
           COMMAND ${CMAKE_CXX_COMPILER} -std=c++17 ${flag} -fsyntax-only
                   -I${PROJECT_SOURCE_DIR}/firmware/include
                   "-I$<JOIN:$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>,;-I>"
                   -x c++ ${PROJECT_SOURCE_DIR}/firmware/include/smartbeam/controller.hpp
           COMMAND_EXPAND_LISTS)
  set_tests_properties(test_refuses${tag} PROPERTIES
    PASS_REGULAR_EXPRESSION "the fault checks need IEEE NaN/inf semantics" TIMEOUT 60)
endforeach()

# The random-input run under AddressSanitizer + UndefinedBehaviorSanitizer, any report fatal.
set(SAN -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
smartbeam_test(test_fuzz_asan SOURCES test_fuzz.cpp OPTIONS ${SAN} -O1 -g LINK ${SAN})
set_tests_properties(test_fuzz_asan PROPERTIES
  ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")

if(SMARTBEAM_HAVE_GENERATED)
  smartbeam_test(test_builtin SOURCES test_builtin.cpp)

  # Every generated header compiles on its own as C99 and as C++17, warnings as errors; it is included from a
  # one-line translation unit (twice, to check the include guard), as a user would.
  file(GLOB GENERATED_HEADERS CONFIGURE_DEPENDS "${SMARTBEAM_GENERATED_DIR}/*.h")
  foreach(h ${GENERATED_HEADERS})
    get_filename_component(stem ${h} NAME_WE)
    add_test(NAME test_header_c99_${stem}
      COMMAND ${CMAKE_COMMAND} -DCOMPILER=${CMAKE_C_COMPILER} -DLANG=c -DHEADER=${h}
              -DWORK=${CMAKE_CURRENT_BINARY_DIR}/header_checks -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_header.cmake)
    add_test(NAME test_header_cxx17_${stem}
      COMMAND ${CMAKE_COMMAND} -DCOMPILER=${CMAKE_CXX_COMPILER} -DLANG=c++ -DHEADER=${h}
              -DWORK=${CMAKE_CURRENT_BINARY_DIR}/header_checks -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_header.cmake)
  endforeach()
  # All of them in one translation unit: no name clashes between headers.
  add_test(NAME test_header_all_together
    COMMAND ${CMAKE_COMMAND} -DCOMPILER=${CMAKE_C_COMPILER} -DLANG=c "-DHEADER=${GENERATED_HEADERS}"
            -DWORK=${CMAKE_CURRENT_BINARY_DIR}/header_checks -DNAME=all -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_header.cmake)

  # The executable: arguments, exit codes, JSON summary, CSV.
  add_test(NAME test_smartbeam_loop_cli
    COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:smartbeam-loop> -DWORK=${CMAKE_CURRENT_BINARY_DIR}/cli
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.cmake)
  set_tests_properties(test_smartbeam_loop_cli PROPERTIES TIMEOUT 60)

  # Processor-in-the-loop on a Cortex-M4F in QEMU (tools/mcu-pil.sh): every recorded sample bit-identical with
  # the host build, the footprint and instruction targets of issue 8, no allocator, no soft double in a float
  # step. Skipped (exit 77) only when the cross toolchain or QEMU is not installed.
  add_test(NAME test_mcu_pil
    COMMAND bash ${PROJECT_SOURCE_DIR}/tools/mcu-pil.sh --check --skip-if-no-toolchain
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(test_mcu_pil PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77)
  if(Python3_EXECUTABLE)  # the environment the tests run in (tools/run-tests.sh passes it)
    set_tests_properties(test_mcu_pil PROPERTIES ENVIRONMENT "SMARTBEAM_PYTHON=${Python3_EXECUTABLE}")
  endif()
endif()
