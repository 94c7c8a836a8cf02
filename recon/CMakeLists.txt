file(GLOB_RECURSE recon_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(tomofluid_recon ${recon_sources})
add_library(tomofluid::recon ALIAS tomofluid_recon)
target_include_directories(tomofluid_recon
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tomofluid_recon
  PUBLIC tomofluid::calib tomofluid::capture Eigen3::Eigen yaml-cpp ${OpenCV_LIBS}
  OpenMP::OpenMP_CXX
  PRIVATE tomofluid::base spdlog::spdlog fmt::fmt hwy::hwy)
if(TOMOFLUID_WITH_OPENVDB)
  target_link_libraries(tomofluid_recon PRIVATE OpenVDB::openvdb)
  target_compile_definitions(tomofluid_recon PUBLIC TOMOFLUID_WITH_OPENVDB=1)
endif()
if(TOMOFLUID_WITH_MPI)
  # MPI is called from this one file only: its headers and definitions are that file's, so the
  # rest of the library compiles the same with and without MPI.
  target_link_libraries(tomofluid_recon PRIVATE ${MPI_C_LIBRARIES})
  set_source_files_properties(src/pipeline/mpi_ranks.cpp PROPERTIES
    INCLUDE_DIRECTORIES "${MPI_C_INCLUDE_DIRS}"
    # mpi.h in C++ would pull in the C++ bindings (deprecated since MPI 2.2, removed in 3.0)
    COMPILE_DEFINITIONS "TOMOFLUID_WITH_MPI=1;OMPI_SKIP_MPICXX=1;MPICH_SKIP_MPICXX=1")
endif()
# The SIMD kernels of the solvers' per-voxel steps do every lane's arithmetic in the scalar
# formula's order: no fused multiply-adds on the targets that have them, so that every CPU and
# the scalar reference give the same floats.
set_source_files_properties(src/temporal/volume_flow_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
