# tomofluid_synth: ground truth. The smoke simulator, phantoms, synthetic rigs and `Synthesize`
# (a rig, a recording and the true volumes) that tests, benchmarks and the demo share, and
# `Evaluate`, which scores a reconstruction against that truth. Above recon: it renders with
# recon's projector and reads its volumes.
file(GLOB_RECURSE synth_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(tomofluid_synth ${synth_sources})
add_library(tomofluid::synth ALIAS tomofluid_synth)
target_include_directories(tomofluid_synth
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tomofluid_synth
  PUBLIC tomofluid::recon Eigen3::Eigen
  PRIVATE spdlog::spdlog fmt::fmt OpenMP::OpenMP_CXX)
