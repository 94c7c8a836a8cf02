cmake_minimum_required(VERSION 3.22)
project(TomoFluid VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TOMOFLUID_WITH_ARAVIS "Build the Aravis (GigE Vision / USB3 Vision) capture backend" ON)
option(TOMOFLUID_WITH_V4L2 "Build the V4L2 capture backend" ON)
option(TOMOFLUID_WITH_OPENVDB "Write OpenVDB volumes" ON)
option(TOMOFLUID_WITH_MPI
       "Spread recon's windows over MPI ranks (mpirun, srun); on where CMake finds MPI" ON)
option(TOMOFLUID_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TOMOFLUID_BUILD_BENCH "Build the benchmark programs" ON)
option(TOMOFLUID_SANITIZE "Build with AddressSanitizer and UBSan" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(cmake/Dependencies.cmake)

add_compile_options(-Wall -Wextra)
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  # -O3 enables the vectorizer on the projector's inner loops; no -march=native so binaries
  # move between machines.
  add_compile_options(-O3)
endif()
if(TOMOFLUID_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(base)
add_subdirectory(calib)
add_subdirectory(capture)
add_subdirectory(recon)
add_subdirectory(synth)
add_subdirectory(tools)

if(TOMOFLUID_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

message(STATUS "TomoFluid ${PROJECT_VERSION}: build type ${CMAKE_BUILD_TYPE}")
message(STATUS "  Aravis backend : ${TOMOFLUID_WITH_ARAVIS}")
message(STATUS "  V4L2 backend   : ${TOMOFLUID_WITH_V4L2}")
message(STATUS "  OpenVDB output : ${TOMOFLUID_WITH_OPENVDB}")
message(STATUS "  MPI ranks      : ${TOMOFLUID_WITH_MPI}")
message(STATUS "  tests / bench  : ${TOMOFLUID_BUILD_TESTS} / ${TOMOFLUID_BUILD_BENCH}")
