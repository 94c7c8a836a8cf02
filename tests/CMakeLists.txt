include(GoogleTest)

# Shared test helpers (synthetic phantoms, temp dirs).
file(GLOB common_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/common/*.cpp")
add_library(tomofluid_testing STATIC ${common_sources})
target_include_directories(tomofluid_testing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/common)
target_link_libraries(tomofluid_testing PUBLIC tomofluid::synth tomofluid::recon GTest::gtest)

# Tests that stream from Aravis's fake GigE Vision camera, a separate process sending UDP on
# loopback at its own frame rate or trigger tick. What they check (no frame lost at 100-200 Hz,
# groups aligned within a fraction of a period, a late or stopped camera, the CLI recording for
# --seconds, Aravis's packet and frame timeouts of tens of ms) is real-time behaviour that a
# loaded machine can break without a bug. They carry the label `timing`: tools/setup.sh --test
# runs them in a second pass with retries (ctest -L timing --repeat until-pass:3) and reports
# them apart. A gtest filter (':'-separated patterns).
set(capture_timing_tests "CaptureAravis.*:CaptureRobust.*")

# One GoogleTest executable per folder; each test is registered with CTest by discovery.
foreach(module calib capture recon e2e)
  file(GLOB ${module}_tests CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${module}/*.cpp")
  if(${module}_tests)
    add_executable(test_${module} ${${module}_tests})
    target_link_libraries(test_${module} PRIVATE tomofluid_testing GTest::gtest_main
      spdlog::spdlog fmt::fmt)
    target_compile_definitions(test_${module} PRIVATE
      TOMOFLUID_CLI="$<TARGET_FILE:tomofluid>"
      TOMOFLUID_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    add_dependencies(test_${module} tomofluid)
    # The tests that measure real-time behaviour are registered apart with the label `timing`
    # (below); the others must pass on a loaded machine.
    set(filter "")
    if(DEFINED ${module}_timing_tests)
      set(filter "-${${module}_timing_tests}")
    endif()
    gtest_discover_tests(test_${module}
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
      DISCOVERY_TIMEOUT 60
      TEST_FILTER "${filter}"
      # ctest -j runs several OpenMP programs on few cores; spinning threads then starve each
      # other (measured: a 2 s test took 25 s). Passive waiting keeps parallel tests fast.
      PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")
    if(DEFINED ${module}_timing_tests)
      gtest_discover_tests(test_${module}
        WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
        DISCOVERY_TIMEOUT 60
        TEST_FILTER "${${module}_timing_tests}"
        PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE"
                   LABELS timing)
    endif()
  endif()
endforeach()

# The volume I/O tests read .vdb files back through OpenVDB directly.
if(TARGET test_recon)
  # test_projector runs the SIMD kernels of every instruction set the CPU has (Highway).
  target_link_libraries(test_recon PRIVATE hwy::hwy)
endif()
if(TOMOFLUID_WITH_OPENVDB AND TARGET test_recon)
  target_link_libraries(test_recon PRIVATE OpenVDB::openvdb)
endif()

# The calib tests check the rig solve's private cost functions (calib/src/reprojection_cost.hpp)
# with Ceres' GradientChecker.
if(TARGET test_calib)
  target_include_directories(test_calib PRIVATE ${PROJECT_SOURCE_DIR}/calib/src)
  target_link_libraries(test_calib PRIVATE Ceres::ceres mrcal::mrcal)
endif()

# The end-to-end tests compare what the CLI wrote with the library's readers and metrics.
if(TARGET test_e2e)
  target_link_libraries(test_e2e PRIVATE tomofluid_recon)
  # test_mpi_cli.cpp runs the CLI under mpirun (skipped without MPI).
  if(TOMOFLUID_WITH_MPI AND MPIEXEC_EXECUTABLE)
    target_compile_definitions(test_e2e PRIVATE TOMOFLUID_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  endif()
endif()
