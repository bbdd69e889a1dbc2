# smartbeam_add_header_set(<name> DIRECTORY <dir> [C_ONLY])
#
# An INTERFACE library <name> for a set of headers written by `smartbeam codegen --out <dir>` (the user's own
# case, rate or controllers): <dir> on the include path, and smartbeam::firmware linked so that the C++
# controllers read it (smartbeam/builtin.hpp for a complete set). With C_ONLY the firmware (and so Eigen and
# C++) is left out: for a C99 project that includes the headers and, where generated, the C step functions
# (smartbeam codegen --c-step) alone. Shipped with the package and used by the build tree alike.
#
# The set header pins each member's sha256 (SB_<MEMBER>_FILE_SHA256): every member is checked against it here, and
# each header is a configure dependency, so a member edited after generation (a gain's sign flipped) stops the
# configure, at once or at the next build, naming the file.
function(smartbeam_check_header_set dir)
  set(umbrella "${dir}/smartbeam_generated.h")
  if(NOT EXISTS "${umbrella}")
    message(FATAL_ERROR "smartbeam: ${dir} has no set header smartbeam_generated.h; write the whole set with "
                        "`smartbeam codegen --out ${dir}`")
  endif()
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${umbrella}")
  set(pin_re "^#define SB_[A-Z0-9_]+_FILE_SHA256 \"([0-9a-f]+)\"  /\\* sha256 of (smartbeam_[a-z0-9_]+\\.h) \\*/$")
  file(STRINGS "${umbrella}" pins REGEX "${pin_re}")
  if(NOT pins)
    message(WARNING "smartbeam: ${umbrella} pins no member checksums (a set written before they existed): its "
                    "members are not checked; regenerate it with `smartbeam codegen --out ${dir}`")
  endif()
  foreach(pin IN LISTS pins)
    string(REGEX REPLACE "${pin_re}" "\\1;\\2" pair "${pin}")
    list(GET pair 0 want)
    list(GET pair 1 member)
    if(NOT EXISTS "${dir}/${member}")
      message(FATAL_ERROR "smartbeam: ${dir}/${member}, a member of the set, is missing; regenerate the whole set")
    endif()
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${dir}/${member}")
    file(SHA256 "${dir}/${member}" got)
    if(NOT got STREQUAL want)
      message(FATAL_ERROR "smartbeam: ${dir}/${member} is not the header its set header pins (sha256 ${got}, "
                          "pinned ${want}): it was edited after generation; regenerate the whole set with "
                          "`smartbeam codegen --out ${dir}` (never edit a generated header)")
    endif()
  endforeach()
endfunction()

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
  smartbeam_check_header_set("${dir}")
  add_library(${name} INTERFACE)
  target_include_directories(${name} INTERFACE "${dir}")
  if(NOT SBH_C_ONLY)
    target_link_libraries(${name} INTERFACE smartbeam::firmware)
  endif()
endfunction()
