# tomofluid_base: what every module shares (the strict YAML reader). It depends on nothing of
# the project, so calib, capture and recon may all link it.
file(GLOB_RECURSE base_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(tomofluid_base ${base_sources})
add_library(tomofluid::base ALIAS tomofluid_base)
target_include_directories(tomofluid_base
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tomofluid_base
  PUBLIC yaml-cpp
  PRIVATE fmt::fmt)
