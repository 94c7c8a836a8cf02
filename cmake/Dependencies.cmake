# Every find_package of the project lives here (STYLE.md). tools/setup.sh installs them all.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
# aruco detects Kalibr AprilGrids (libapriltag cannot: issue 4); calib3d for board poses.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs aruco calib3d)
find_package(mrcal REQUIRED)
# Chessboards (BoardType::kChessboard): mrcal's own detector, Debian's libmrgingham-dev.
find_package(mrgingham REQUIRED)
# The rig solve (calib/src/solve.cpp): Debian's libceres-dev 2.1.
find_package(Ceres 2.1 REQUIRED)
# The projector's SIMD kernels, dispatched at run time (recon/src/projector/projector_simd.cpp).
find_package(hwy REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(apriltag REQUIRED IMPORTED_TARGET apriltag)

if(TOMOFLUID_WITH_ARAVIS)
  # aravis-0.8.pc requires libusb-1.0; without libusb-1.0-0-dev this check fails.
  pkg_check_modules(aravis REQUIRED IMPORTED_TARGET aravis-0.8)
endif()
if(TOMOFLUID_WITH_V4L2)
  pkg_check_modules(libv4l2 REQUIRED IMPORTED_TARGET libv4l2)
endif()
if(TOMOFLUID_WITH_OPENVDB)
  # Debian ships FindOpenVDB.cmake in its cmake/OpenVDB folder rather than a config file.
  list(APPEND CMAKE_MODULE_PATH "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB")
  find_package(OpenVDB REQUIRED)
endif()
if(TOMOFLUID_WITH_MPI)
  # Optional: without MPI the build is complete and a run is one process. Debian's Open MPI
  # (libopenmpi-dev; openmpi-bin has mpirun). Only MPI's C API is used (pipeline/mpi_ranks.cpp).
  find_package(MPI COMPONENTS C)
  if(NOT MPI_C_FOUND)
    message(STATUS "MPI not found: recon runs as one process (libopenmpi-dev adds MPI ranks)")
    set(TOMOFLUID_WITH_MPI OFF)
  endif()
endif()
if(TOMOFLUID_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
