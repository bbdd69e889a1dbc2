# smartbeam_add_header_set(<name> DIRECTORY <dir> [C_ONLY])
#
# An INTERFACE library <name> for a set of headers written by `smartbeam codegen --out <dir>` (the user's own
# case, rate or controllers): <dir> on the include path, and smartbeam::firmware linked so that the C++
# controllers read it (smartbeam/builtin.hpp for a complete set). With C_ONLY the firmware (and so Eigen and
# C++) is left out: for a C99 project that includes the headers and, where generated, the C step functions
# (smartbeam codegen --c-step) alone. Shipped with the package and used by the build tree alike.
function(smartbeam_add_header_set name)
  cmake_parse_arguments(SBH "C_ONLY" "DIRECTORY" "" ${ARGN})
  if(NOT SBH_DIRECTORY)
    message(FATAL_ERROR "smartbeam_add_header_set(${name}): DIRECTORY <dir> is required")
  endif()
  get_filename_component(dir "${SBH_DIRECTORY}" ABSOLUTE)
  if(NOT EXISTS "${dir}/smartbeam_plant.h")
    message(FATAL_ERROR "smartbeam_add_header_set(${name}): ${dir} has no smartbeam_plant.h; write the set with "
                        "`smartbeam codegen --out ${dir}` first")
  endif()
  add_library(${name} INTERFACE)
  target_include_directories(${name} INTERFACE "${dir}")
  if(NOT SBH_C_ONLY)
    target_link_libraries(${name} INTERFACE smartbeam::firmware)
  endif()
endfunction()
