# Hand-written firmware (header-only) and the generated headers of the built-in case.
add_library(smartbeam_firmware INTERFACE)
target_include_directories(smartbeam_firmware INTERFACE
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_SOURCE_DIR}/generated)
target_link_libraries(smartbeam_firmware INTERFACE Eigen3::Eigen)
